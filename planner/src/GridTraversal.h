#pragma once
// Exact grid traversal (Amanatides & Woo 1987), planner-internal: the one walk behind a route's
// cost, its validity and the grid reference's move costs, so no two of them disagree about
// which cells a segment crosses or for how long.

#include <algorithm>
#include <cmath>
#include <limits>

#include "regolith/mapping/Grid.h"

namespace regolith::planner::detail {

// Calls f(column, row, t0, t1) for every cell the segment a -> b crosses, in order, with
// [t0, t1] (fractions of the segment) the part inside it; columns and rows may lie off the
// grid, and only cells the segment runs through for a positive length (over 1e-9 of a cell):
// a corner or an edge merely touched, or an end point lying on a cell boundary, does not visit
// the cell beyond. So the walk is the same in both directions (a roadmap edge checked one way
// is travelled the other) and immune to rounding at boundaries; end points are the state
// checker's. Stops early when f returns false.
template <typename F>
void traverseCells(const mapping::GridGeometry& g, const mapping::Position& a,
                   const mapping::Position& b, F&& f) {
  constexpr double kNever = std::numeric_limits<double>::infinity();
  const mapping::Position d = b - a;
  const mapping::Position rel = (a - g.origin_m) / g.resolution_m;
  long x = static_cast<long>(std::floor(rel.x())), y = static_cast<long>(std::floor(rel.y()));
  const int step_x = d.x() > 0 ? 1 : -1, step_y = d.y() > 0 ? 1 : -1;
  const auto firstCrossing = [&](double start, long cell, int step, double dv) -> double {
    if (dv == 0) return kNever;
    const double boundary = static_cast<double>(cell + (step > 0 ? 1 : 0));
    return (boundary - start) * g.resolution_m / dv;
  };
  double t_max_x = firstCrossing(rel.x(), x, step_x, d.x());
  double t_max_y = firstCrossing(rel.y(), y, step_y, d.y());
  const double t_delta_x = d.x() != 0 ? g.resolution_m / std::abs(d.x()) : kNever;
  const double t_delta_y = d.y() != 0 ? g.resolution_m / std::abs(d.y()) : kNever;
  const double length = d.norm(), min_piece = 1e-9 * g.resolution_m;
  double t = 0;
  while (true) {
    const double next = std::min({t_max_x, t_max_y, 1.0});
    if ((next - t) * length > min_piece && !f(x, y, t, next)) return;
    if (next >= 1) return;
    if (t_max_x < t_max_y) {
      t = t_max_x, t_max_x += t_delta_x, x += step_x;
    } else {
      t = t_max_y, t_max_y += t_delta_y, y += step_y;
    }
  }
}

}  // namespace regolith::planner::detail
