// The grid reference: a deterministic 16-connected A* over the cost field, the optimum every
// planner's route is reported against (RoutePlanner.h, gridOptimalRoute).
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <queue>
#include <vector>

#include "GridTraversal.h"
#include "absl/strings/str_cat.h"
#include "regolith/planner/RoutePlanner.h"

namespace regolith::planner {
namespace {

absl::Status checkEndpoint(const CostField& field, const Position& p, const char* which) {
  if (!p.allFinite()) return absl::InvalidArgumentError(absl::StrCat(which, " is not finite"));
  const auto& g = field.geometry();
  if (!g.contains(p)) {
    const auto max = g.max_m();
    return absl::OutOfRangeError(
        absl::StrCat(which, " (", p.x(), ", ", p.y(), ") m is outside the map [", g.origin_m.x(),
                     ", ", g.origin_m.y(), "]-[", max.x(), ", ", max.y(), "] m"));
  }
  if (!field.traversable(p)) {
    return absl::FailedPreconditionError(absl::StrCat(
        which, " (", p.x(), ", ", p.y(), ") m is on an obstacle (lethal or forbidden cell)"));
  }
  return absl::OkStatus();
}

constexpr double kInfinity = std::numeric_limits<double>::infinity();

// A move between cell centres with the cells it crosses and the length inside each, by the
// same exact traversal as CostField::segmentCost, so edge costs need no coordinate arithmetic.
struct MoveStencil {
  struct Piece {
    int dr, dc;
    double length_m;
  };
  int dr, dc;
  std::vector<Piece> pieces;
};

std::vector<MoveStencil> moveStencils(double resolution_m) {
  // The 8 neighbours plus the knight moves: routes may leave a cell at 26.6 degrees as well
  // as at multiples of 45.
  static constexpr std::array<std::array<int, 2>, 16> kMoves = {{{0, 1},
                                                                 {1, 0},
                                                                 {0, -1},
                                                                 {-1, 0},
                                                                 {1, 1},
                                                                 {1, -1},
                                                                 {-1, 1},
                                                                 {-1, -1},
                                                                 {1, 2},
                                                                 {2, 1},
                                                                 {-1, 2},
                                                                 {-2, 1},
                                                                 {1, -2},
                                                                 {2, -1},
                                                                 {-1, -2},
                                                                 {-2, -1}}};
  // A grid big enough for every move from the centre of cell (3, 3).
  mapping::GridGeometry unit;
  unit.resolution_m = resolution_m;
  unit.rows = unit.columns = 7;
  const Position from = unit.centreOf({3, 3});
  std::vector<MoveStencil> out;
  for (const auto& m : kMoves) {
    MoveStencil s{m[0], m[1], {}};
    const Position to = unit.centreOf({3 + m[0], 3 + m[1]});
    const double length = (to - from).norm();
    detail::traverseCells(unit, from, to, [&](long x, long y, double t0, double t1) {
      s.pieces.push_back({static_cast<int>(y) - 3, static_cast<int>(x) - 3, (t1 - t0) * length});
      return true;
    });
    out.push_back(std::move(s));
  }
  return out;
}

}  // namespace

absl::Status checkEndpoints(const CostField& field, const Position& start, const Position& goal) {
  if (auto s = checkEndpoint(field, start, "start"); !s.ok()) return s;
  return checkEndpoint(field, goal, "goal");
}

namespace {

// The route the search's moves encode, start to goal: the endpoints and the cell centres
// between, followed back from the target cell to the source.
template <typename Stencils>
std::vector<Position> traceBack(const mapping::GridGeometry& g, const Stencils& stencils,
                                const std::vector<std::uint8_t>& move, std::size_t source,
                                std::size_t target, const Position& start, const Position& goal) {
  std::vector<Position> route = {goal};
  for (std::size_t v = target;;) {
    const int r = static_cast<int>(v / g.columns), c = static_cast<int>(v % g.columns);
    route.push_back(g.centreOf({r, c}));
    if (v == source) break;
    const auto& m = stencils[move[v]];
    v = static_cast<std::size_t>(r - m.dr) * g.columns + (c - m.dc);
  }
  route.push_back(start);
  std::reverse(route.begin(), route.end());
  return route;
}

}  // namespace

absl::StatusOr<std::vector<Position>> gridOptimalRoute(const CostField& field,
                                                       const Position& start,
                                                       const Position& goal) {
  return gridOptimalRoute(field, start, goal, std::chrono::steady_clock::time_point::max());
}

absl::StatusOr<std::vector<Position>> gridOptimalRoute(
    const CostField& field, const Position& start, const Position& goal,
    std::chrono::steady_clock::time_point deadline, const std::function<bool()>& cancelled) {
  if (auto s = checkEndpoints(field, start, goal); !s.ok()) return s;
  const auto& g = field.geometry();
  const auto s_idx = *g.indexOf(start), g_idx = *g.indexOf(goal);
  // Within one traversable cell the straight segment is the optimum; going through the
  // cell's centre would only add length.
  if (s_idx.row == g_idx.row && s_idx.column == g_idx.column)
    return std::vector<Position>{start, goal};
  const auto stencils = moveStencils(g.resolution_m);
  // Per-metre weight of a cell, infinite on obstacles: read from the field, not copied (a
  // 4096^2 map would spend more time allocating than searching).
  const auto weightAt = [&](int r, int c) {
    return field.traversable(mapping::Index{r, c}) ? 1.0 + field.cellCost({r, c}) : kInfinity;
  };
  // Per cell: the best cost so far (float: the search only ranks; the route's cost is the exact
  // integral afterwards) and the move that reached it (kNoMove for none).
  constexpr std::uint8_t kNoMove = 0xFF;
  const std::size_t cells = static_cast<std::size_t>(g.rows) * g.columns;
  std::vector<float> dist(cells, std::numeric_limits<float>::infinity());
  std::vector<std::uint8_t> move(cells, kNoMove);
  // A*: no metre costs less than the cheapest cell, so that times the distance to the goal is a
  // consistent heuristic (on ground of one price, exact: the search runs straight at the goal).
  const Position goal_centre = g.centreOf(g_idx);
  const double floor = field.minCostPerMetre();
  const auto heuristic = [&](int r, int c) {
    return floor * (g.centreOf({r, c}) - goal_centre).norm();
  };
  using Entry = std::pair<double, std::size_t>;  // (f = g + h, cell)
  std::priority_queue<Entry, std::vector<Entry>, std::greater<>> open;
  const std::size_t source = static_cast<std::size_t>(s_idx.row) * g.columns + s_idx.column;
  const std::size_t target = static_cast<std::size_t>(g_idx.row) * g.columns + g_idx.column;
  dist[source] = static_cast<float>(field.segmentCost(start, g.centreOf(s_idx)));
  open.push({dist[source] + heuristic(s_idx.row, s_idx.column), source});
  std::size_t expansions = 0;
  while (!open.empty()) {
    if (++expansions % 256 == 1) {  // from the first: a spent budget stops it at once
      if (std::chrono::steady_clock::now() >= deadline)
        return absl::DeadlineExceededError("the grid search did not finish within the budget");
      if (cancelled && cancelled()) return absl::CancelledError("planning was cancelled");
    }
    const auto [f, u] = open.top();
    open.pop();
    const int r = static_cast<int>(u / g.columns), c = static_cast<int>(u % g.columns);
    if (f > dist[u] + heuristic(r, c) + 1e-9) continue;  // stale entry
    if (u == target) break;
    for (std::size_t mi = 0; mi < stencils.size(); ++mi) {
      const auto& m = stencils[mi];
      const int nr = r + m.dr, nc = c + m.dc;
      if (nr < 0 || nc < 0 || nr >= g.rows || nc >= g.columns) continue;
      // A diagonal move runs exactly through the corner its two side cells share: it may not
      // squeeze between them when either is an obstacle (a rover has a width).
      if (std::abs(m.dr) == 1 && std::abs(m.dc) == 1 &&
          (!std::isfinite(weightAt(r + m.dr, c)) || !std::isfinite(weightAt(r, c + m.dc))))
        continue;
      double edge = 0;
      for (const auto& piece : m.pieces) {
        const double w = weightAt(r + piece.dr, c + piece.dc);
        edge = std::isfinite(w) ? edge + w * piece.length_m : w;  // inf * 0 would be NaN
        if (!std::isfinite(edge)) break;
      }
      if (!std::isfinite(edge)) continue;
      const std::size_t v = static_cast<std::size_t>(nr) * g.columns + nc;
      if (v == source) continue;  // the traceback ends there
      const float nd = static_cast<float>(dist[u] + edge);
      if (nd < dist[v]) {
        dist[v] = nd;
        move[v] = static_cast<std::uint8_t>(mi);
        open.push({nd + heuristic(nr, nc), v});
      }
    }
  }
  if (!std::isfinite(dist[target])) {
    return absl::NotFoundError(absl::StrCat("goal (", goal.x(), ", ", goal.y(),
                                            ") m is unreachable from start (", start.x(), ", ",
                                            start.y(), ") m"));
  }
  return traceBack(g, stencils, move, source, target, start, goal);
}

}  // namespace regolith::planner
