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
  // Clamped to the grid in double before the cast: bounds far outside the map (1e12 m) would
  // otherwise overflow int and land anywhere.
  const Eigen::Array2d lo = ((region.min - grid.origin_m) / grid.resolution_m).array().floor();
  const Eigen::Array2d hi = ((region.max - grid.origin_m) / grid.resolution_m).array().ceil();
  const auto clampTo = [](double v, int limit) {
    return static_cast<int>(std::clamp(v, 0.0, static_cast<double>(limit)));
  };
  const int c0 = clampTo(lo.x(), grid.columns), r0 = clampTo(lo.y(), grid.rows);
  const int c1 = clampTo(hi.x(), grid.columns), r1 = clampTo(hi.y(), grid.rows);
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

absl::Status noObservedCells(const Region& region) {
  return absl::FailedPreconditionError(
      absl::StrCat("region [", region.min.x(), ", ", region.min.y(), "]-[", region.max.x(), ", ",
                   region.max.y(), "] m has no observed cells: an octree of it would be empty"));
}

}  // namespace regolith::mapping
