#pragma once
// A time-stamped multi-channel log with optional per-sample labels, on one common clock.

#include <Eigen/Core>
#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::telemetry {

using Timestamp = std::int64_t;  // [ns]
constexpr std::int32_t kUnlabelled = -1;

// Row-major so that one channel over time is contiguous: [channel, sample].
using ChannelMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct Recording {
  std::string name;                  // usually the source file
  std::string source;                // the log this came from; segments of one log share it
  std::vector<Timestamp> time_ns;    // one per sample, strictly increasing
  std::vector<std::string> columns;  // names of the rows of `values`
  ChannelMatrix values;              // [columns, samples]
  std::vector<std::int32_t> labels;  // class index per sample or kUnlabelled; empty: none

  Eigen::Index sampleCount() const { return static_cast<Eigen::Index>(time_ns.size()); }
  // The log this recording belongs to: `source`, or its own name when it has none.
  const std::string& log() const { return source.empty() ? name : source; }
  // Row of `values` holding the named column; NotFound names the recording and the column.
  absl::StatusOr<Eigen::Index> columnIndex(const std::string& column) const;
  // Rows for the named columns, in the given order.
  absl::StatusOr<std::vector<Eigen::Index>> columnIndices(
      const std::vector<std::string>& names) const;
};

}  // namespace regolith::telemetry
