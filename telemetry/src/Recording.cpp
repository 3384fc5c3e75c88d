#include "regolith/telemetry/Recording.h"

#include <algorithm>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace regolith::telemetry {

absl::StatusOr<Eigen::Index> Recording::columnIndex(const std::string& column) const {
  const auto it = std::find(columns.begin(), columns.end(), column);
  if (it == columns.end()) {
    return absl::NotFoundError(absl::StrCat(name, ": no column '", column, "'"));
  }
  return static_cast<Eigen::Index>(it - columns.begin());
}

absl::StatusOr<std::vector<Eigen::Index>> Recording::columnIndices(
    const std::vector<std::string>& names) const {
  std::vector<Eigen::Index> rows;
  rows.reserve(names.size());
  for (const auto& n : names) {
    auto row = columnIndex(n);
    if (!row.ok()) return row.status();
    rows.push_back(*row);
  }
  return rows;
}

}  // namespace regolith::telemetry
