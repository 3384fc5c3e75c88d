#pragma once
// Route planning over a CostField: OMPL planners (as plug-ins selected by name) with an
// optimisation objective equal to the cost field's integral, and a deterministic 16-connected
// Dijkstra on the same field as the grid-optimal reference.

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

struct PlanRequest {
  Position start = Position::Zero();
  Position goal = Position::Zero();
  PlannerKind planner = PlannerKind::kInformedRrtStar;
  double time_budget_s = 1.0;
  std::function<bool()> cancelled;  // polled by the planner; true stops it early
};

struct Route {
  std::vector<Position> waypoints;  // map metres, start first
  RouteStats stats;
  double grid_optimal_cost = 0;
  double ratio_to_grid_optimum = 0;
  bool exact = false;
  double planning_time_s = 0;
  std::string planner;
};

// The grid optimum from start to goal: waypoints (start, cell centres, goal) and its cost.
// OutOfRange for an endpoint outside the map, FailedPrecondition for one on an obstacle,
// NotFound when the goal cannot be reached.
absl::StatusOr<std::vector<Position>> gridOptimalRoute(const CostField& field,
                                                       const Position& start, const Position& goal);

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
