#pragma once
// Loads the recordings a DatasetSpec describes: reads each stream by header name, resamples
// every stream onto the common clock over the streams' overlap, trims idle stretches, and
// reports what it found.

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/DatasetSpec.h"

namespace regolith::classifier {

struct StreamFinding {
  std::string stream;
  double median_rate_hz = 0;
  std::size_t rows = 0;
};

struct RecordingFinding {
  std::string name;       // e.g. "CONCRETE/1"
  std::string label;      // class-folders: the folder; labelled-csv: "(per row)"
  double duration_s = 0;  // after alignment, before trimming
  double idle_trimmed_s = 0;
  std::vector<StreamFinding> streams;
};

struct DatasetReport {
  std::vector<RecordingFinding> recordings;
  std::vector<std::string> skipped;   // "<name>: <why>" for incomplete recordings
  std::vector<double> class_seconds;  // per class, after trimming
  double idle_trimmed_s = 0;
};

struct LoadedDataset {
  std::vector<telemetry::Recording>
      recordings;  // one per kept segment; `source` groups segments of one log
  std::vector<std::string> class_names;
  DatasetReport report;
};

absl::StatusOr<LoadedDataset> loadDataset(const DatasetSpec& spec);

// Resamples samples (time, values [channels, n]) onto t0 + k / rate_hz for t0 + k / rate_hz in
// [t0, t1]; exposed for tests and benchmarks.
telemetry::ChannelMatrix resample(const std::vector<telemetry::Timestamp>& time_ns,
                                  const telemetry::ChannelMatrix& values, telemetry::Timestamp t0,
                                  telemetry::Timestamp t1, double rate_hz, ResampleMode mode,
                                  std::vector<telemetry::Timestamp>* grid_ns = nullptr);

}  // namespace regolith::classifier
