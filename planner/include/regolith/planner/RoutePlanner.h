#pragma once
// Route planning over a CostField, in three stages within one time budget:
//   1. a deterministic 16-connected A* on the field: the grid optimum, the reference every
//      route is reported against, and the homotopy to start from;
//   2. any-angle refinement of that route under the field's exact integral (shortcuts,
//      pattern search; never raises the cost);
//   3. the chosen OMPL planner (plug-ins selected by name) for the time left, its informed
//      samplers confined from the start to the states that can still beat stage 2, and its
//      answer refined the same way.
// The route returned is the cheapest of stages 2 and 3; with `grid_seed` off, OMPL alone.

#include <chrono>
#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/planner/CostField.h"

namespace regolith::planner {

enum class PlannerKind {
  kRrtStar,
  kInformedRrtStar,
  kBitStar,
  kPrmStar,
  kRrtConnect,
  kAbitStar,
  kAitStar,
  kLazyPrmStar,
  kFmtStar,
};

// "rrt*", "informed-rrt*", "bit*", "prm*", "rrt-connect", "abit*", "ait*", "lazy-prm*", "fmt*";
// NotFound for anything else.
absl::StatusOr<PlannerKind> plannerFromName(const std::string& name);
std::string plannerName(PlannerKind kind);
std::vector<std::string> plannerNames();
std::vector<PlannerKind> plannerKinds();  // every planner, in plannerNames() order

struct PlanRequest {
  Position start = Position::Zero();
  Position goal = Position::Zero();
  PlannerKind planner = PlannerKind::kInformedRrtStar;
  // Wall-clock time for all stages [s]; a caller that spent some already (building the cost
  // field) passes what is left.
  double time_budget_s = 1.0;
  std::function<bool()> cancelled;  // polled by the planner; true stops it early
  // Stages 1-2 seed OMPL and compete with it; false: OMPL's route alone (planner comparisons).
  bool grid_seed = true;
};

struct Route {
  std::vector<Position> waypoints;  // map metres, start first
  RouteStats stats;
  // The grid optimum's cost (gridOptimalRoute); for a "direct" route, proven optimal, its own.
  double grid_optimal_cost = 0;
  double ratio_to_grid_optimum = 0;
  bool exact = false;          // reaches the goal: always, since only exact routes are returned
  double planning_time_s = 0;  // all stages
  std::string planner;
  // Which stage's route this is: "grid" (refined grid route), "planner" (OMPL's, refined) or
  // "direct" (start = goal, or the straight segment, which nothing can beat).
  std::string stage;
};

// InvalidArgument for a non-finite endpoint, OutOfRange for one outside the map,
// FailedPrecondition for one on an obstacle.
absl::Status checkEndpoints(const CostField& field, const Position& start, const Position& goal);

// The grid optimum from start to goal: waypoints (start, cell centres, goal) and its cost.
// Errors as checkEndpoints, and NotFound when the goal cannot be reached.
absl::StatusOr<std::vector<Position>> gridOptimalRoute(const CostField& field,
                                                       const Position& start, const Position& goal);
// The same search, abandoned with DeadlineExceeded once `deadline` passes (checked every 256
// expansions) or when `cancelled` returns true (Cancelled).
absl::StatusOr<std::vector<Position>> gridOptimalRoute(
    const CostField& field, const Position& start, const Position& goal,
    std::chrono::steady_clock::time_point deadline, const std::function<bool()>& cancelled = {});

// Plans with OMPL and reports the route against the grid optimum. Errors as for
// gridOptimalRoute, plus InvalidArgument for a non-positive time budget and Cancelled /
// DeadlineExceeded when no route was found before the request was cancelled or timed out.
absl::StatusOr<Route> planRoute(const CostField& field, const PlanRequest& request);

// A PRM* / LazyPRM* planner that keeps its roadmap for one cost field, so repeated rehearsal
// queries on the same map version grow one roadmap instead of starting over. Queries are
// serialised (OMPL planners are not thread-safe).
class RoadmapPlanner {
 public:
  static bool supports(PlannerKind kind);
  RoadmapPlanner(std::shared_ptr<const CostField> field, PlannerKind kind);  // kind: supports()
  ~RoadmapPlanner();
  RoadmapPlanner(const RoadmapPlanner&) = delete;
  RoadmapPlanner& operator=(const RoadmapPlanner&) = delete;

  // As planRoute; InvalidArgument for another planner kind than the roadmap's.
  absl::StatusOr<Route> plan(const PlanRequest& request);
  std::size_t milestones() const;
  const CostField& field() const;

 private:
  struct Impl;
  std::unique_ptr<Impl> impl_;
};

}  // namespace regolith::planner
