#include "regolith/telemetry/LabelledCsv.h"

#include <algorithm>
#include <charconv>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "regolith/telemetry/CsvTable.h"

namespace regolith::telemetry {
absl::StatusOr<Recording> readLabelledCsv(const std::string& path,
                                          const std::vector<std::string>& class_names) {
  CsvColumns columns;
  columns.time_column = kTimeColumn;
  columns.time_unit = "ns";
  columns.label_column = kLabelColumn;
  columns.label_required = false;
  auto table = readCsvTable(path, columns);
  if (!table.ok()) return table.status();
  Recording rec;
  rec.name = path;
  rec.time_ns = std::move(table->time_ns);
  rec.columns = std::move(table->columns);
  rec.values = std::move(table->values);
  rec.labels.reserve(table->labels.size());
  for (std::size_t r = 0; r < table->labels.size(); ++r) {
    const auto it = std::find(class_names.begin(), class_names.end(), table->labels[r]);
    if (it == class_names.end()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ":", r + 2, ": column '", kLabelColumn,
                                                     "': unknown class '", table->labels[r], "'"));
    }
    rec.labels.push_back(static_cast<std::int32_t>(it - class_names.begin()));
  }
  return rec;
}

absl::Status writeLabelledCsv(const std::string& path, const Recording& recording,
                              const std::vector<std::string>& class_names) {
  std::ofstream out(path);
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write"));
  out << kTimeColumn;
  for (const auto& c : recording.columns) out << ',' << c;
  const bool labelled = !recording.labels.empty();
  if (labelled) out << ',' << kLabelColumn;
  out << '\n';
  char buf[32];
  for (Eigen::Index i = 0; i < recording.sampleCount(); ++i) {
    out << recording.time_ns[i];
    for (Eigen::Index c = 0; c < recording.values.rows(); ++c) {
      auto [p, ec] = std::to_chars(buf, buf + sizeof buf, recording.values(c, i));
      out << ',' << absl::string_view(buf, static_cast<std::size_t>(p - buf));
    }
    if (labelled) {
      const auto label = recording.labels[i];
      if (label < 0 || label >= static_cast<std::int32_t>(class_names.size())) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": sample ", i, " has label ", label, " outside the class list"));
      }
      out << ',' << class_names[label];
    }
    out << '\n';
  }
  if (!out) return absl::DataLossError(absl::StrCat(path, ": write failed"));
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::string>> listCsvFiles(const std::string& directory) {
  std::error_code ec;
  if (!std::filesystem::is_directory(directory, ec)) {
    return absl::NotFoundError(absl::StrCat(directory, ": not a directory"));
  }
  std::vector<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(directory)) {
    if (entry.is_regular_file() && entry.path().extension() == ".csv") {
      files.push_back(entry.path().string());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace regolith::telemetry
