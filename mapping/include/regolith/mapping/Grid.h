#pragma once
// Grid geometry in map metres. Cells are addressed by Index{row, column}: row 0 is the
// southern-most row (y grows with the row), column 0 the western-most. Layers are Eigen
// matrices [rows, columns] with this indexing.

#include <Eigen/Core>
#include <optional>

#include "absl/status/statusor.h"

namespace regolith::mapping {

using Position = Eigen::Vector2d;  // map metres (x east, y north)
using Layer = Eigen::MatrixXf;     // [rows, columns]

struct Index {
  int row = 0;
  int column = 0;
  bool operator==(const Index& o) const { return row == o.row && column == o.column; }
};

// An axis-aligned region [min, max] in map metres.
struct Region {
  Position min = Position::Zero();
  Position max = Position::Zero();
};

struct GridGeometry {
  Position origin_m = Position::Zero();  // south-west corner of cell (0, 0)
  double resolution_m = 0.5;
  int rows = 0;
  int columns = 0;

  std::optional<Index> indexOf(const Position& p) const;
  Position centreOf(const Index& i) const;
  bool contains(const Position& p) const { return indexOf(p).has_value(); }
  Position max_m() const { return origin_m + Position(columns, rows) * resolution_m; }
  Region extent() const { return {origin_m, max_m()}; }
};

// The cells of `grid` that a region overlaps, as a sub-grid; OutOfRange when they don't meet,
// InvalidArgument when min > max or a bound is not finite.
struct CellRange {
  int row0 = 0, column0 = 0, rows = 0, columns = 0;
  GridGeometry geometry;  // of the sub-grid
};
absl::StatusOr<CellRange> cellsIn(const GridGeometry& grid, const Region& region);

// FailedPrecondition for an export that needs observed cells (an octree) over a region that
// has none; names the region.
absl::Status noObservedCells(const Region& region);

}  // namespace regolith::mapping
