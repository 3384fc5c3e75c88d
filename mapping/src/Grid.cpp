#include "regolith/mapping/Grid.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace regolith::mapping {

std::optional<Index> GridGeometry::indexOf(const Position& p) const {
  if (!p.allFinite()) return std::nullopt;
  const double c = std::floor((p.x() - origin_m.x()) / resolution_m);
  const double r = std::floor((p.y() - origin_m.y()) / resolution_m);
  if (c < 0 || r < 0 || c >= columns || r >= rows) return std::nullopt;
  return Index{static_cast<int>(r), static_cast<int>(c)};
}

Position GridGeometry::centreOf(const Index& i) const {
  return origin_m + Position(i.column + 0.5, i.row + 0.5) * resolution_m;
}

absl::StatusOr<CellRange> cellsIn(const GridGeometry& grid, const Region& region) {
  if (!region.min.allFinite() || !region.max.allFinite()) {
    return absl::InvalidArgumentError("region bounds must be finite");
  }
  if ((region.min.array() > region.max.array()).any()) {
    return absl::InvalidArgumentError(absl::StrCat("region min (", region.min.x(), ", ",
                                                   region.min.y(), ") exceeds max (",
                                                   region.max.x(), ", ", region.max.y(), ")"));
  }
  const auto lo = ((region.min - grid.origin_m) / grid.resolution_m).array().floor();
  const auto hi = ((region.max - grid.origin_m) / grid.resolution_m).array().ceil();
  const int c0 = std::max(0, static_cast<int>(lo.x())), r0 = std::max(0, static_cast<int>(lo.y()));
  const int c1 = std::min(grid.columns, static_cast<int>(hi.x()));
  const int r1 = std::min(grid.rows, static_cast<int>(hi.y()));
  if (c1 <= c0 || r1 <= r0) {
    const auto max = grid.max_m();
    return absl::OutOfRangeError(
        absl::StrCat("region [", region.min.x(), ", ", region.min.y(), "]-[", region.max.x(), ", ",
                     region.max.y(), "] m does not overlap the map [", grid.origin_m.x(), ", ",
                     grid.origin_m.y(), "]-[", max.x(), ", ", max.y(), "] m"));
  }
  CellRange range;
  range.row0 = r0;
  range.column0 = c0;
  range.rows = r1 - r0;
  range.columns = c1 - c0;
  range.geometry.origin_m = grid.origin_m + Position(c0, r0) * grid.resolution_m;
  range.geometry.resolution_m = grid.resolution_m;
  range.geometry.rows = range.rows;
  range.geometry.columns = range.columns;
  return range;
}

}  // namespace regolith::mapping
