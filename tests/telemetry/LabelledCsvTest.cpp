#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "regolith/telemetry/LabelledCsv.h"

namespace regolith::telemetry {
namespace {

Recording ramp(int samples, int channels, std::vector<std::int32_t> labels) {
  Recording r;
  r.name = "ramp";
  for (int c = 0; c < channels; ++c) r.columns.push_back("c" + std::to_string(c));
  r.values.resize(channels, samples);
  for (int i = 0; i < samples; ++i) {
    r.time_ns.push_back(i * 10'000'000LL);
    for (int c = 0; c < channels; ++c) r.values(c, i) = static_cast<float>(100 * c + i);
  }
  r.labels = std::move(labels);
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
  auto rec = ramp(5, 2, {0, 0, 1, 1, 1});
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
