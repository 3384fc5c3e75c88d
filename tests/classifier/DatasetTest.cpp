#include <gtest/gtest.h>

#include <filesystem>
#include <fstream>

#include "regolith/classifier/DatasetLoader.h"

namespace regolith::classifier {
namespace {
namespace fs = std::filesystem;

const std::string kVulpiSpec = std::string(REGOLITH_SOURCE_DIR) + "/data/specs/vulpi.yaml";

class TempDir {
 public:
  TempDir()
      : path_(fs::temp_directory_path() /
              ("regolith_ds_" + std::to_string(::getpid()) + "_" + std::to_string(n_++))) {
    fs::remove_all(path_);
    fs::create_directories(path_);
  }
  ~TempDir() { fs::remove_all(path_); }
  std::string write(const std::string& rel, const std::string& text) const {
    fs::create_directories((path_ / rel).parent_path());
    std::ofstream(path_ / rel) << text;
    return (path_ / rel).string();
  }
  std::string str() const { return path_.string(); }

 private:
  static inline int n_ = 0;
  fs::path path_;
};

// class-folders at 4 Hz: stream imu (imu_<id>.csv, column a) and wheels (pro_<id>.csv, column b).
DatasetSpec twoStreamClassFolders(const std::string& root) {
  DatasetSpec spec;
  spec.root = root;
  spec.layout = Layout::kClassFolders;
  spec.rate_hz = 4;
  spec.streams = {{"imu", "imu", "time", "s", {"a"}, ResampleMode::kLinear, true},
                  {"wheels", "pro", "time", "s", {"b"}, ResampleMode::kHold, true}};
  return spec;
}

TEST(VulpiDataset, LoadsWithTheShippedSpec) {
  auto spec = DatasetSpec::load(kVulpiSpec);
  ASSERT_TRUE(spec.ok()) << spec.status();
  auto data = loadDataset(*spec);
  ASSERT_TRUE(data.ok()) << data.status();
  EXPECT_EQ(data->class_names,
            (std::vector<std::string>{"CONCRETE", "DIRT_ROAD", "PLOUGHED", "UNPLOUGHED"}));
  EXPECT_EQ(data->report.recordings.size(), 18u);
  EXPECT_TRUE(data->report.skipped.empty());
  double total = 0;
  for (const auto& r : data->report.recordings) {
    total += r.duration_s;
    ASSERT_EQ(r.streams.size(), 2u);
    EXPECT_NEAR(r.streams[0].median_rate_hz, 50, 3) << r.name;    // IMU
    EXPECT_NEAR(r.streams[1].median_rate_hz, 15, 1.5) << r.name;  // wheels
  }
  EXPECT_NEAR(total, 820, 40);  // about 14 minutes (dataset README)
  // Class balance as the README says: DIRT_ROAD ~81 s, PLOUGHED ~314 s.
  EXPECT_NEAR(data->report.class_seconds[1], 81, 5);
  EXPECT_NEAR(data->report.class_seconds[2], 314, 15);
  const auto& rec = data->recordings.front();
  EXPECT_EQ(rec.columns, (std::vector<std::string>{"wx", "wy", "wz", "ax", "ay", "az", "velL",
                                                   "velR", "curL", "curR"}));
  EXPECT_EQ(rec.time_ns[1] - rec.time_ns[0], 20'000'000);  // 50 Hz clock
  EXPECT_TRUE(rec.values.allFinite());
  auto imu = spec->inputChannels("imu");
  ASSERT_TRUE(imu.ok());
  EXPECT_EQ(imu->size(), 6u);
  EXPECT_EQ(spec->inputChannels("fused")->size(), 10u);
  EXPECT_EQ(spec->inputChannels("lidar").status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(Resample, LinearInterpolatesAndHoldKeepsTheLastSample) {
  const std::vector<telemetry::Timestamp> t = {0, 100, 300};
  telemetry::ChannelMatrix v(1, 3);
  v << 0, 10, 30;
  std::vector<telemetry::Timestamp> grid;
  // 1e7 Hz: a 100 ns period.
  const auto lin = resample(t, v, 0, 300, 1e7, ResampleMode::kLinear, &grid);
  ASSERT_EQ(lin.cols(), 4);
  EXPECT_EQ(grid, (std::vector<telemetry::Timestamp>{0, 100, 200, 300}));
  EXPECT_FLOAT_EQ(lin(0, 2), 20);
  const auto hold = resample(t, v, 0, 300, 1e7, ResampleMode::kHold);
  EXPECT_FLOAT_EQ(hold(0, 2), 10);
  EXPECT_FLOAT_EQ(hold(0, 3), 30);
}

TEST(Dataset, IdleStretchesAreTrimmedAndReported) {
  TempDir dir;
  std::string csv = "t,v,label\n";
  for (int i = 0; i < 1000; ++i) {
    const bool stopped = i >= 400 && i < 700;  // 3 s stop at 100 Hz
    csv += std::to_string(i * 10) + "," + (stopped ? "0.0" : "0.5") + ",rock\n";
  }
  dir.write("log_a.csv", csv);
  DatasetSpec spec;
  spec.root = dir.str();
  spec.rate_hz = 100;
  spec.streams = {{"odo", "log", "t", "ms", {"v"}, ResampleMode::kLinear, true}};
  spec.idle = {{"v"}, 0.05, 2.0};
  auto data = loadDataset(spec);
  ASSERT_TRUE(data.ok()) << data.status();
  ASSERT_EQ(data->recordings.size(), 2u);
  EXPECT_EQ(data->recordings[0].source, data->recordings[1].source);
  EXPECT_EQ(data->recordings[0].sampleCount(), 400);
  EXPECT_EQ(data->recordings[1].sampleCount(), 300);
  EXPECT_NEAR(data->report.idle_trimmed_s, 3.0, 1e-9);
  // A stop shorter than min_seconds stays.
  spec.idle.min_seconds = 5;
  EXPECT_EQ(loadDataset(spec)->recordings.size(), 1u);
}

TEST(Dataset, AClassLeftOutOfTheSpecStaysUnlabelled) {
  // Unseen terrain: gravel rows exist in the log, but the spec trains on rock and sand only.
  TempDir dir;
  dir.write("log.csv", "time_ns,a,label\n0,1,rock\n10,1,gravel\n20,1,sand\n");
  DatasetSpec spec;
  spec.root = dir.str();
  spec.rate_hz = 100;  // rows 10 ms apart
  spec.classes = {"rock", "sand"};
  spec.streams = {{"s", "", "time_ns", "ms", {"a"}, ResampleMode::kLinear, true}};
  auto data = loadDataset(spec);
  ASSERT_TRUE(data.ok()) << data.status();
  EXPECT_EQ(data->recordings[0].labels, (std::vector<std::int32_t>{0, telemetry::kUnlabelled, 1}));
}

TEST(Dataset, IncompleteRecordingIsSkippedByName) {
  TempDir dir;
  const std::string imu = "time,a\n0,1\n0.5,2\n1.0,3\n";
  const std::string pro = "time,b\n0,1\n1.0,2\n";
  dir.write("SAND/imu_1.csv", imu);
  dir.write("SAND/pro_1.csv", pro);
  dir.write("SAND/imu_2.csv", imu);  // no pro_2.csv
  dir.write("ROCK/imu_1.csv", imu);
  dir.write("ROCK/pro_1.csv", pro);
  const DatasetSpec spec = twoStreamClassFolders(dir.str());
  auto data = loadDataset(spec);
  ASSERT_TRUE(data.ok()) << data.status();
  EXPECT_EQ(data->class_names, (std::vector<std::string>{"ROCK", "SAND"}));
  EXPECT_EQ(data->recordings.size(), 2u);
  ASSERT_EQ(data->report.skipped.size(), 1u);
  EXPECT_NE(data->report.skipped[0].find("SAND/2: no pro_2.csv"), std::string::npos)
      << data->report.skipped[0];
  EXPECT_EQ(data->recordings[0].sampleCount(), 5);  // 0 .. 1 s at 4 Hz
}

TEST(Dataset, BadInputNamesTheFileAndField) {
  TempDir dir;
  dir.write("SAND/imu_1.csv", "time,a\n0,1\n1,2\n");
  dir.write("SAND/pro_1.csv", "time,c\n0,1\n1,2\n");  // lacks column b
  const DatasetSpec spec = twoStreamClassFolders(dir.str());
  auto data = loadDataset(spec);
  ASSERT_EQ(data.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(data.status().message().find("pro_1.csv:1: missing column 'b'"), std::string::npos)
      << data.status();

  const auto bad_unit =
      dir.write("bad_unit.yaml",
                "root: .\nlayout: labelled-csv\nrate_hz: 10\n"
                "streams: [{name: s, time_column: t, time_unit: minutes, channels: [a]}]\n");
  auto s = DatasetSpec::load(bad_unit);
  ASSERT_EQ(s.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(s.status().message().find("streams[0].time_unit"), std::string::npos) << s.status();
  const auto bad_layout =
      dir.write("bad_layout.yaml", "root: .\nlayout: zip\nrate_hz: 10\nstreams: []\n");
  EXPECT_NE(DatasetSpec::load(bad_layout).status().message().find("layout"), std::string::npos);
  const auto typo = dir.write("typo.yaml", "root: .\nlayout: labelled-csv\nrate: 10\n");
  EXPECT_NE(DatasetSpec::load(typo).status().message().find("rate: unknown key"),
            std::string::npos);
  EXPECT_EQ(DatasetSpec::load(dir.str() + "/none.yaml").status().code(),
            absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace regolith::classifier
