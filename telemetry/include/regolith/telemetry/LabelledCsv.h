#pragma once
// The `labelled-csv` log layout: one CSV per recording with a header row, a `time_ns` column,
// numeric channel columns and a `label` column holding the class name of each sample.

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::telemetry {

inline constexpr const char* kTimeColumn = "time_ns";
inline constexpr const char* kLabelColumn = "label";

// Reads a labelled CSV. Labels are mapped to indices of `class_names`; an unknown label is
// InvalidArgument naming file, row and value. Non-numeric or non-finite values, and time that
// does not increase, are InvalidArgument naming file, row and column.
absl::StatusOr<Recording> readLabelledCsv(const std::string& path,
                                          const std::vector<std::string>& class_names);

// Writes `recording` in the same layout (labels as class names).
absl::Status writeLabelledCsv(const std::string& path, const Recording& recording,
                              const std::vector<std::string>& class_names);

// All `*.csv` files of a directory, sorted by name.
absl::StatusOr<std::vector<std::string>> listCsvFiles(const std::string& directory);

}  // namespace regolith::telemetry
