#pragma once
// A CSV log read by header name: one time column (converted to ns), numeric channels and an
// optional text label column. Errors name the file, the row (1-based line) and the column.

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::telemetry {

struct CsvColumns {
  std::string time_column = "time_ns";
  std::string time_unit = "ns";       // s, ms, us or ns
  std::vector<std::string> channels;  // empty: every column but time and label, in file order
  std::string label_column;           // empty: none
  bool label_required = true;         // false: a missing label column just yields no labels
};

struct CsvTable {
  std::vector<Timestamp> time_ns;    // strictly increasing
  std::vector<std::string> columns;  // channel names, in `values` row order
  ChannelMatrix values;              // [channels, rows]
  std::vector<std::string> labels;   // one per row when a label column was asked for
};

// ns per unit for "s", "ms", "us", "ns"; InvalidArgument otherwise.
absl::StatusOr<double> timeUnitToNs(const std::string& unit);

// InvalidArgument for an empty file, a missing column, a row with the wrong field count, a
// value that is not a finite number, or a timestamp that does not increase (duplicates too).
absl::StatusOr<CsvTable> readCsvTable(const std::string& path, const CsvColumns& columns);

}  // namespace regolith::telemetry
