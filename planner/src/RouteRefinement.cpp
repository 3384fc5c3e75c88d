#include "RouteRefinement.h"

#include <array>
#include <cmath>

namespace regolith::planner::detail {
namespace {

// A change must gain more than this share of the cost: rounding never moves a waypoint.
constexpr double kGain = 1e-12;
// A shortcut scan gives up after this many chords in a row that do not pay.
constexpr int kShortcutMisses = 8;
constexpr int kMaxSweepsPerStep = 8;

bool expired(const Deadline& deadline) { return std::chrono::steady_clock::now() >= deadline; }

std::vector<Position> shortcut(const CostField& field, const std::vector<Position>& route,
                               const Deadline& deadline) {
  if (route.size() <= 2) return route;
  std::vector<Position> out = {route.front()};
  std::size_t i = 0;
  while (i + 1 < route.size()) {
    std::size_t best = i + 1;
    double along = 0;  // cost of the route from i to j
    int misses = 0;
    for (std::size_t j = i + 1; j < route.size(); ++j) {
      along += field.segmentCost(route[j - 1], route[j]);
      if (j == i + 1) continue;
      const double chord = field.segmentCost(route[i], route[j]);
      if (chord <= along * (1 + kGain)) {
        best = j, misses = 0;
      } else if (++misses > kShortcutMisses || expired(deadline)) {
        break;
      }
    }
    out.push_back(route[best]);
    i = best;
  }
  return out;
}

// Pattern search over the interior waypoints at each step size; returns when no move helps.
void patternSearch(const CostField& field, std::vector<Position>& route,
                   const Deadline& deadline) {
  static const std::array<Position, 8> kDirections = {
      Position(1, 0),  Position(-1, 0),
      Position(0, 1),  Position(0, -1),
      Position(M_SQRT1_2, M_SQRT1_2),   Position(M_SQRT1_2, -M_SQRT1_2),
      Position(-M_SQRT1_2, M_SQRT1_2),  Position(-M_SQRT1_2, -M_SQRT1_2)};
  const double cell = field.geometry().resolution_m;
  for (double step = cell; step >= cell / 64; step /= 2) {
    for (int sweep = 0; sweep < kMaxSweepsPerStep; ++sweep) {
      bool improved = false;
      for (std::size_t k = 1; k + 1 < route.size(); ++k) {
        if (expired(deadline)) return;
        const Position& prev = route[k - 1];
        const Position& next = route[k + 1];
        double local = field.segmentCost(prev, route[k]) + field.segmentCost(route[k], next);
        if (field.segmentCost(prev, next) <= local * (1 + kGain)) {
          route.erase(route.begin() + static_cast<std::ptrdiff_t>(k));
          --k;
          improved = true;
          continue;
        }
        for (const auto& d : kDirections) {
          const Position candidate = route[k] + step * d;
          if (!field.traversable(candidate)) continue;
          const double c = field.segmentCost(prev, candidate) + field.segmentCost(candidate, next);
          if (c < local * (1 - kGain)) {
            route[k] = candidate, local = c;
            improved = true;
          }
        }
      }
      if (!improved) break;
    }
  }
}

std::vector<Position> subdivide(const std::vector<Position>& route, double max_piece_m) {
  std::vector<Position> out = {route.front()};
  for (std::size_t k = 1; k < route.size(); ++k) {
    const Position& a = route[k - 1];
    const Position& b = route[k];
    const int pieces = std::max(1, static_cast<int>(std::ceil((b - a).norm() / max_piece_m)));
    for (int p = 1; p < pieces; ++p) out.push_back(a + (b - a) * (static_cast<double>(p) / pieces));
    out.push_back(b);
  }
  return out;
}

}  // namespace

std::vector<Position> refineRoute(const CostField& field, std::vector<Position> route,
                                  Deadline deadline) {
  if (route.size() <= 2) return route;
  const double before = field.routeCost(route);
  std::vector<Position> best = route;
  double best_cost = before;
  const auto keep = [&](const std::vector<Position>& r) {
    const double c = field.routeCost(r);
    if (c <= best_cost) best = r, best_cost = c;
  };
  route = shortcut(field, route, deadline);
  keep(route);
  patternSearch(field, route, deadline);
  keep(route);
  if (!expired(deadline)) {
    route = subdivide(route, 2 * field.geometry().resolution_m);
    patternSearch(field, route, deadline);
    route = shortcut(field, route, deadline);
    patternSearch(field, route, deadline);
    keep(route);
  }
  return best;
}

}  // namespace regolith::planner::detail
