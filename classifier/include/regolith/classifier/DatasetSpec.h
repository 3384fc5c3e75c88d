#pragma once
// A dataset described by a small YAML spec: where the logs are, how they are laid out, which
// streams and channels (by header name) to read, the common clock and idle trimming.
//
//   root: ../shared/data/vulpi          # relative to the spec file
//   layout: class-folders               # or labelled-csv
//   rate_hz: 50
//   classes: [CONCRETE, DIRT_ROAD, PLOUGHED, UNPLOUGHED]   # optional: order and subset
//   streams:
//     - {name: imu, prefix: imu, time_column: time, time_unit: s,
//        channels: [wx, wy, wz, ax, ay, az], resample: linear}
//     - {name: wheels, prefix: pro, time_column: time, time_unit: s,
//        channels: [velL, velR, curL, curR], resample: hold}
//   idle: {speed_channels: [velL, velR], threshold: 0.05, min_seconds: 2}   # optional
//
// Layouts: `class-folders` reads <root>/<CLASS>/<prefix>_<id>.csv, the folder is the label and
// the files sharing <id> are one recording; `labelled-csv` reads every <root>/*.csv (or
// <prefix>*.csv) as one recording with all streams in it and a per-row `label_column`.
// Streams with `role: pose` are read but are not classifier inputs.

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::classifier {

enum class Layout { kClassFolders, kLabelledCsv };
enum class ResampleMode { kLinear, kHold };

struct StreamSpec {
  std::string name;
  std::string prefix;  // file prefix (class-folders); optional file-name prefix (labelled-csv)
  std::string time_column = "time";
  std::string time_unit = "s";
  std::vector<std::string> channels;
  ResampleMode resample = ResampleMode::kLinear;
  bool input = true;  // false for `role: pose`
};

struct IdleTrimming {
  std::vector<std::string> speed_channels;  // empty: no trimming
  double threshold = 0.05;                  // idle while mean |speed| < threshold (channel units)
  double min_seconds = 2.0;                 // only stretches at least this long are cut
};

struct DatasetSpec {
  std::string source;  // the spec file, for messages
  std::string root;    // resolved
  Layout layout = Layout::kLabelledCsv;
  double rate_hz = 100;
  std::vector<std::string> classes;  // empty (class-folders): every sub-folder, sorted
  std::vector<StreamSpec> streams;
  std::string label_column = "label";
  IdleTrimming idle;

  // InvalidArgument naming the file and key for anything malformed; `root_override`, when
  // given, replaces `root` (e.g. from the command line).
  static absl::StatusOr<DatasetSpec> load(const std::string& path,
                                          const std::string& root_override = "");
  absl::Status validate() const;

  // Channel names of the input streams named in `input_set` ("a,b"; "fused" = every input
  // stream), in stream order. InvalidArgument for an unknown stream.
  absl::StatusOr<std::vector<std::string>> inputChannels(const std::string& input_set) const;
};

// The spec of the simulator's logs: labelled-csv at the logs' rate (100 Hz unless simulated at
// another) with streams imu (6), joints (3 x wheels) and pose, idle stretches (mean wheel speed
// < 0.3 rad/s for 1 s) trimmed.
DatasetSpec simulatorSpec(const std::string& root, const std::vector<std::string>& classes,
                          int wheels = 4, double rate_hz = 100);
// Writes a spec as YAML (the simulator puts one beside its logs).
absl::Status writeSpec(const DatasetSpec& spec, const std::string& path,
                       const std::string& root_as_written);

}  // namespace regolith::classifier
