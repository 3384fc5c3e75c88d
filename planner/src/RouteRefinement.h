#pragma once
// Any-angle tightening of a route under a cost field's exact integral, planner-internal: the
// stage between the grid search (a route in the right homotopy, bent to the grid's 16
// headings) and OMPL (which may find another one). Every step keeps the route valid and never
// raises its cost, so the result is at least as good as its input.

#include <chrono>
#include <vector>

#include "regolith/planner/CostField.h"

namespace regolith::planner::detail {

using Deadline = std::chrono::steady_clock::time_point;

// 1. Shortcuts: from each kept waypoint, the farthest later one whose chord costs no more
//    than the route between them.
// 2. Pattern search: each interior waypoint moves in 8 directions by steps from one cell down
//    to 1/64 cell while that lowers the cost of its two segments (or is dropped when its
//    neighbours' chord is no dearer).
// 3. Segments over two cells long are split and searched again, so the route can bend where
//    the cost does; then 1 and 2 once more.
// Stops early (with the best route so far) at the deadline. `route` must be valid, first and
// last waypoints fixed.
std::vector<Position> refineRoute(const CostField& field, std::vector<Position> route,
                                  Deadline deadline);

}  // namespace regolith::planner::detail
