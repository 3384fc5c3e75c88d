#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "regolith/telemetry/LabelledCsv.h"

namespace regolith::telemetry {
namespace {

// Five samples of two channels at 100 Hz, labelled rock, rock, sand, sand, sand.
Recording fiveSamples() {
  Recording r;
  r.name = "five";
  r.columns = {"a", "b"};
  r.values.resize(2, 5);
  r.values << 0.5f, -1.25f, 3, 1e-7f, 42, 7, 8, 9.75f, -0.5f, 1e6f;
  for (int i = 0; i < 5; ++i) r.time_ns.push_back(i * 10'000'000LL);
  r.labels = {0, 0, 1, 1, 1};
  return r;
}

class CsvTest : public ::testing::Test {
 protected:
  std::string write(const std::string& text) {
    // CTest runs every test in its own process, in parallel: the pid keeps files apart.
    const auto p =
        std::filesystem::temp_directory_path() /
        ("regolith_csv_" + std::to_string(::getpid()) + "_" + std::to_string(counter_++) + ".csv");
    std::ofstream(p) << text;
    files_.push_back(p);
    return p.string();
  }
  void TearDown() override {
    for (const auto& f : files_) std::filesystem::remove(f);
  }
  std::vector<std::filesystem::path> files_;
  int counter_ = 0;
};

TEST_F(CsvTest, RoundTripsARecording) {
  auto rec = fiveSamples();
  const auto path = write("");
  ASSERT_TRUE(writeLabelledCsv(path, rec, {"rock", "sand"}).ok());
  auto back = readLabelledCsv(path, {"rock", "sand"});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->time_ns, rec.time_ns);
  EXPECT_EQ(back->labels, rec.labels);
  EXPECT_EQ(back->columns, rec.columns);
  EXPECT_TRUE(back->values.isApprox(rec.values));
}

TEST_F(CsvTest, ErrorsNameFileRowAndColumn) {
  const auto nan = write("time_ns,a,label\n0,1.0,rock\n10,nan,rock\n");
  auto r = readLabelledCsv(nan, {"rock"});
  ASSERT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find(nan + ":3"), std::string::npos) << r.status();
  EXPECT_NE(r.status().message().find("'a'"), std::string::npos);

  const auto backwards = write("time_ns,a\n10,1\n5,2\n");
  r = readLabelledCsv(backwards, {});
  ASSERT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find(":3: column 'time_ns': decreasing time 5"), std::string::npos)
      << r.status();

  const auto duplicated = write("time_ns,a\n10,1\n10,2\n");
  r = readLabelledCsv(duplicated, {});
  EXPECT_NE(r.status().message().find("duplicated time 10"), std::string::npos) << r.status();

  const auto short_row = write("time_ns,a,b\n10,1,2\n20,1\n");
  r = readLabelledCsv(short_row, {});
  EXPECT_NE(r.status().message().find(":3: expected 3 fields, got 2"), std::string::npos)
      << r.status();

  const auto unknown = write("time_ns,a,label\n0,1,gravel\n");
  r = readLabelledCsv(unknown, {"rock", "sand"});
  EXPECT_NE(r.status().message().find("unknown class 'gravel'"), std::string::npos);

  EXPECT_EQ(readLabelledCsv(write(""), {}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(readLabelledCsv("/no/such/file.csv", {}).status().code(), absl::StatusCode::kNotFound);
}


}  // namespace
}  // namespace regolith::telemetry
