#include "regolith/planner/RoutePlanner.h"

#include <ompl/base/objectives/PathLengthOptimizationObjective.h>
#include <ompl/base/samplers/informed/PathLengthDirectInfSampler.h>
#include <ompl/base/spaces/RealVectorStateSpace.h>
#include <ompl/geometric/SimpleSetup.h>
#include <ompl/geometric/planners/fmt/FMT.h>
#include <ompl/geometric/planners/informedtrees/ABITstar.h>
#include <ompl/geometric/planners/informedtrees/AITstar.h>
#include <ompl/geometric/planners/informedtrees/BITstar.h>
#include <ompl/geometric/planners/prm/LazyPRMstar.h>
#include <ompl/geometric/planners/prm/PRMstar.h>
#include <ompl/geometric/planners/rrt/InformedRRTstar.h>
#include <ompl/geometric/planners/rrt/RRTConnect.h>
#include <ompl/geometric/planners/rrt/RRTstar.h>
#include <ompl/util/Console.h>

#include <array>
#include <chrono>
#include <cmath>
#include <limits>
#include <mutex>

#include "RouteRefinement.h"
#include "absl/strings/str_cat.h"

namespace regolith::planner {
namespace ob = ompl::base;
namespace og = ompl::geometric;

namespace {

constexpr double kBlockedCostPerMetre = 1e6;

constexpr std::array<std::pair<PlannerKind, const char*>, 9> kPlanners = {{
    {PlannerKind::kRrtStar, "rrt*"},
    {PlannerKind::kInformedRrtStar, "informed-rrt*"},
    {PlannerKind::kBitStar, "bit*"},
    {PlannerKind::kPrmStar, "prm*"},
    {PlannerKind::kRrtConnect, "rrt-connect"},
    {PlannerKind::kAbitStar, "abit*"},
    {PlannerKind::kAitStar, "ait*"},
    {PlannerKind::kLazyPrmStar, "lazy-prm*"},
    {PlannerKind::kFmtStar, "fmt*"},
}};

Position toPosition(const ob::State* s) {
  const auto* v = s->as<ob::RealVectorStateSpace::StateType>();
  return {v->values[0], v->values[1]};
}

// The cost of the best route found before OMPL starts (stage 2), shared by an objective and
// the informed samplers it hands out; infinite when there is none.
using SeedCost = std::shared_ptr<double>;

// The direct path-length informed sampler, confined from the first sample to the ellipse of
// routes that can beat the seed: the planner's own best cost once it has a better one.
class SeededInformedSampler : public ob::PathLengthDirectInfSampler {
 public:
  SeededInformedSampler(const ob::ProblemDefinitionPtr& problem, unsigned int max_calls,
                        SeedCost seed, double min_cost_per_m)
      : ob::PathLengthDirectInfSampler(problem, max_calls),
        seed_(std::move(seed)),
        per_metre_(min_cost_per_m) {}
  bool sampleUniform(ob::State* state, const ob::Cost& max_cost) override {
    return ob::PathLengthDirectInfSampler::sampleUniform(state, cap(max_cost));
  }
  // BIT* samples a shell between two costs; both become lengths, and an empty shell has no
  // sample (the base sampler would reject candidates forever, past any time budget).
  bool sampleUniform(ob::State* state, const ob::Cost& min_cost,
                     const ob::Cost& max_cost) override {
    const ob::Cost low(min_cost.value() / per_metre_), high = cap(max_cost);
    if (!(low.value() < high.value())) return false;
    return ob::PathLengthDirectInfSampler::sampleUniform(state, low, high);
  }
  double getInformedMeasure(const ob::Cost& current) const override {
    return ob::PathLengthDirectInfSampler::getInformedMeasure(cap(current));
  }

 private:
  // A cost bound as the length bound it implies.
  ob::Cost cap(const ob::Cost& c) const {
    return ob::Cost(std::min(c.value(), *seed_) / per_metre_);
  }
  SeedCost seed_;
  double per_metre_;
};

// The cost field's integral as an OMPL objective. No metre costs less than m, the cheapest
// cell's price, so m times the straight-line distance is an admissible heuristic for motions
// and for the cost to go, and a route that can still beat cost c is no longer than c / m: the
// path-length informed set (the direct ellipse sampler) is exact for this objective.
class CostFieldObjective : public ob::OptimizationObjective {
 public:
  CostFieldObjective(const ob::SpaceInformationPtr& si, const CostField& field, SeedCost seed)
      : ob::OptimizationObjective(si), field_(field), seed_(std::move(seed)) {
    description_ = "Regolith cost field integral";
    const double m = field.minCostPerMetre();
    setCostToGoHeuristic([m](const ob::State* s, const ob::Goal* goal) {
      return ob::Cost(m * ob::goalRegionCostToGo(s, goal).value());
    });
  }
  ob::Cost stateCost(const ob::State* s) const override {
    return ob::Cost(1.0 + field_.costAt(toPosition(s)));
  }
  ob::Cost motionCost(const ob::State* a, const ob::State* b) const override {
    const double c = field_.segmentCost(toPosition(a), toPosition(b));
    // Lazy planners cost edges before checking them; a finite penalty keeps their graph search
    // working (an infinite weight makes boost's A* give up), and the edge is rejected on check.
    return ob::Cost(std::isfinite(c) ? c : kBlockedCostPerMetre * (si_->distance(a, b) + 1.0));
  }
  ob::Cost motionCostHeuristic(const ob::State* a, const ob::State* b) const override {
    return ob::Cost(field_.minCostPerMetre() * si_->distance(a, b));
  }
  ob::InformedSamplerPtr allocInformedStateSampler(const ob::ProblemDefinitionPtr& problem,
                                                   unsigned int max_calls) const override {
    return std::make_shared<SeededInformedSampler>(problem, max_calls, seed_,
                                                   field_.minCostPerMetre());
  }

 private:
  const CostField& field_;
  SeedCost seed_;
};

// Motions are valid exactly when the cost field's own sampling finds no obstacle on them, so
// a route OMPL accepts is never scored as crossing a lethal cell.
class CostFieldMotionValidator : public ob::MotionValidator {
 public:
  CostFieldMotionValidator(const ob::SpaceInformationPtr& si, const CostField& field)
      : ob::MotionValidator(si), field_(field) {}
  bool checkMotion(const ob::State* a, const ob::State* b) const override {
    const bool ok = !field_.firstBlockedFraction(toPosition(a), toPosition(b));
    ok ? ++valid_ : ++invalid_;
    return ok;
  }
  bool checkMotion(const ob::State* a, const ob::State* b,
                   std::pair<ob::State*, double>& last_valid) const override {
    const auto blocked = field_.firstBlockedFraction(toPosition(a), toPosition(b));
    if (!blocked) {
      ++valid_;
      return true;
    }
    if (last_valid.first) si_->getStateSpace()->interpolate(a, b, *blocked, last_valid.first);
    last_valid.second = *blocked;
    ++invalid_;
    return false;
  }

 private:
  const CostField& field_;
};

ob::PlannerPtr makePlanner(PlannerKind kind, const ob::SpaceInformationPtr& si) {
  switch (kind) {
    case PlannerKind::kRrtStar:
      return std::make_shared<og::RRTstar>(si);
    case PlannerKind::kInformedRrtStar:
      return std::make_shared<og::InformedRRTstar>(si);
    case PlannerKind::kBitStar:
      return std::make_shared<og::BITstar>(
          si, "kBITstar");  // the k-nearest variant, named as OMPL requires
    case PlannerKind::kPrmStar:
      return std::make_shared<og::PRMstar>(si);
    case PlannerKind::kRrtConnect:
      return std::make_shared<og::RRTConnect>(si);
    case PlannerKind::kAbitStar:
      return std::make_shared<og::ABITstar>(si);
    case PlannerKind::kAitStar:
      return std::make_shared<og::AITstar>(si);
    case PlannerKind::kLazyPrmStar:
      return std::make_shared<og::LazyPRMstar>(si);
    case PlannerKind::kFmtStar: {
      // FMT* draws its samples up front; extended FMT* adds more when those do not connect.
      auto fmt = std::make_shared<og::FMT>(si);
      fmt->setExtendedFMT(true);
      return fmt;
    }
  }
  return nullptr;
}

}  // namespace

absl::StatusOr<PlannerKind> plannerFromName(const std::string& name) {
  for (const auto& [kind, n] : kPlanners) {
    if (name == n) return kind;
  }
  std::string known;
  for (const auto& [kind, n] : kPlanners) known += (known.empty() ? "" : ", ") + std::string(n);
  return absl::NotFoundError(absl::StrCat("planner '", name, "' is not one of ", known));
}

std::string plannerName(PlannerKind kind) {
  for (const auto& [k, n] : kPlanners) {
    if (k == kind) return n;
  }
  return "unknown";
}

std::vector<std::string> plannerNames() {
  std::vector<std::string> out;
  for (const auto& [k, n] : kPlanners) out.emplace_back(n);
  return out;
}

std::vector<PlannerKind> plannerKinds() {
  std::vector<PlannerKind> out;
  for (const auto& [k, n] : kPlanners) out.push_back(k);
  return out;
}

namespace {

// The OMPL problem over a cost field: bounds, validity, motion validator and objective.
std::unique_ptr<og::SimpleSetup> makeSetup(const CostField& field, const SeedCost& seed) {
  static std::once_flag quiet;
  std::call_once(quiet, [] { ompl::msg::setLogLevel(ompl::msg::LOG_WARN); });
  const auto& g = field.geometry();
  auto space = std::make_shared<ob::RealVectorStateSpace>(2);
  ob::RealVectorBounds bounds(2);
  bounds.setLow(0, g.origin_m.x());
  bounds.setLow(1, g.origin_m.y());
  bounds.setHigh(0, g.max_m().x());
  bounds.setHigh(1, g.max_m().y());
  space->setBounds(bounds);
  auto ss = std::make_unique<og::SimpleSetup>(space);
  const auto si = ss->getSpaceInformation();
  ss->setStateValidityChecker(
      [&field](const ob::State* s) { return field.traversable(toPosition(s)); });
  si->setMotionValidator(std::make_shared<CostFieldMotionValidator>(si, field));
  ss->setOptimizationObjective(std::make_shared<CostFieldObjective>(si, field, seed));
  return ss;
}

using Clock = std::chrono::steady_clock;

double secondsSince(Clock::time_point t0) {
  return std::chrono::duration<double>(Clock::now() - t0).count();
}

// Stage 3: OMPL until the deadline (less a little time to refine its answer); its route
// refined, or nothing when it found none.
absl::StatusOr<std::vector<Position>> solveWithOmpl(og::SimpleSetup& ss, const PlanRequest& request,
                                                    Clock::time_point deadline) {
  const double left = std::chrono::duration<double>(deadline - Clock::now()).count();
  auto ptc = ob::timedPlannerTerminationCondition(std::max(left * 0.95, 1e-3));
  if (request.cancelled) {
    ptc =
        ob::plannerOrTerminationCondition(ptc, ob::PlannerTerminationCondition(request.cancelled));
  }
  const auto space = ss.getStateSpace();
  ob::ScopedState<> start(space), goal(space);
  start[0] = request.start.x(), start[1] = request.start.y();
  goal[0] = request.goal.x(), goal[1] = request.goal.y();
  ss.setStartAndGoalStates(start, goal);
  ob::PlannerStatus status = ob::PlannerStatus::UNKNOWN;
  try {
    status = ss.solve(ptc);
  } catch (const ompl::Exception& e) {
    return absl::InternalError(absl::StrCat(plannerName(request.planner), " failed: ", e.what()));
  }
  if (status != ob::PlannerStatus::EXACT_SOLUTION) return std::vector<Position>{};
  if (request.planner == PlannerKind::kRrtConnect) ss.simplifySolution(ptc);
  std::vector<Position> path;
  for (const auto* s : ss.getSolutionPath().getStates()) path.push_back(toPosition(s));
  // An exact answer may end within rounding of the goal.
  if ((path.back() - request.goal).norm() > 1e-9) path.push_back(request.goal);
  return path;
}

absl::StatusOr<Route> solve(og::SimpleSetup& ss, const SeedCost& seed, const CostField& field,
                            const PlanRequest& request) {
  if (!std::isfinite(request.time_budget_s) || request.time_budget_s <= 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("time budget must be > 0 s, got ", request.time_budget_s));
  }
  const auto t0 = Clock::now();
  const auto deadline = t0 + std::chrono::duration_cast<Clock::duration>(
                                 std::chrono::duration<double>(request.time_budget_s));
  Route route;
  route.planner = plannerName(request.planner);
  const auto finish = [&](std::vector<Position> waypoints, std::string stage) {
    route.waypoints = std::move(waypoints);
    route.stage = std::move(stage);
    route.stats = field.evaluate(route.waypoints);
    route.ratio_to_grid_optimum =
        route.grid_optimal_cost > 0 ? route.stats.cost / route.grid_optimal_cost : 1.0;
    route.planning_time_s = secondsSince(t0);
    return route;
  };
  route.exact = true;
  // Start = goal: a zero-length route, its own optimum (OMPL's informed samplers fail on an
  // empty ellipse). A clear straight segment at the cheapest price all the way is optimal too
  // (no metre costs less), and no grid route can beat it: it is its own reference.
  if (auto s = checkEndpoints(field, request.start, request.goal); !s.ok()) return s;
  const double distance = (request.goal - request.start).norm();
  const double straight = field.segmentCost(request.start, request.goal);
  if (distance < 1e-9 || straight <= field.minCostPerMetre() * distance * (1 + 1e-12)) {
    route.grid_optimal_cost = straight;
    return finish({request.start, request.goal}, "direct");
  }
  // Stage 1 (the unreachable goal's NotFound comes from here), within the budget.
  auto grid_route =
      gridOptimalRoute(field, request.start, request.goal, deadline, request.cancelled);
  if (absl::IsDeadlineExceeded(grid_route.status())) {
    return absl::DeadlineExceededError(absl::StrCat(plannerName(request.planner), ": ",
                                                    grid_route.status().message(), " of ",
                                                    request.time_budget_s, " s"));
  }
  if (!grid_route.ok()) return grid_route.status();
  route.grid_optimal_cost = field.routeCost(*grid_route);

  // Stage 2.
  std::vector<Position> best;
  double best_cost = std::numeric_limits<double>::infinity();
  if (request.grid_seed) {
    best = detail::refineRoute(field, *grid_route, t0 + (deadline - t0) / 4);
    best_cost = field.routeCost(best);
  }
  // Stage 3, while time is left.
  *seed = best_cost;
  if (Clock::now() < deadline && !(request.cancelled && request.cancelled())) {
    auto path = solveWithOmpl(ss, request, deadline);
    if (!path.ok()) return path.status();
    if (!path->empty()) {
      auto refined = request.grid_seed ? detail::refineRoute(field, std::move(*path), deadline)
                                       : std::move(*path);
      const double cost = field.routeCost(refined);
      if (cost < best_cost) {
        best = std::move(refined), best_cost = cost;
        return finish(std::move(best), "planner");
      }
    }
  }
  if (!best.empty()) return finish(std::move(best), "grid");
  if (request.cancelled && request.cancelled())
    return absl::CancelledError("planning was cancelled");
  return absl::DeadlineExceededError(absl::StrCat(
      plannerName(request.planner), " found no route within ", request.time_budget_s, " s"));
}

}  // namespace

absl::StatusOr<Route> planRoute(const CostField& field, const PlanRequest& request) {
  auto seed = std::make_shared<double>(std::numeric_limits<double>::infinity());
  auto ss = makeSetup(field, seed);
  ss->setPlanner(makePlanner(request.planner, ss->getSpaceInformation()));
  return solve(*ss, seed, field, request);
}

struct RoadmapPlanner::Impl {
  std::shared_ptr<const CostField> field;
  PlannerKind kind;
  SeedCost seed = std::make_shared<double>(std::numeric_limits<double>::infinity());
  std::unique_ptr<og::SimpleSetup> ss;
  ob::PlannerPtr planner;
  std::mutex mutex;  // OMPL planners are not thread-safe
};

bool RoadmapPlanner::supports(PlannerKind kind) {
  return kind == PlannerKind::kPrmStar || kind == PlannerKind::kLazyPrmStar;
}

RoadmapPlanner::RoadmapPlanner(std::shared_ptr<const CostField> field, PlannerKind kind)
    : impl_(std::make_unique<Impl>()) {
  impl_->field = std::move(field);
  impl_->kind = kind;
  impl_->ss = makeSetup(*impl_->field, impl_->seed);
  impl_->planner = makePlanner(kind, impl_->ss->getSpaceInformation());
  impl_->ss->setPlanner(impl_->planner);
}

RoadmapPlanner::~RoadmapPlanner() = default;

absl::StatusOr<Route> RoadmapPlanner::plan(const PlanRequest& request) {
  if (request.planner != impl_->kind) {
    return absl::InvalidArgumentError(absl::StrCat("this roadmap belongs to ",
                                                   plannerName(impl_->kind), ", not ",
                                                   plannerName(request.planner)));
  }
  std::lock_guard lock(impl_->mutex);
  // Forget the last query's start, goal and solution; keep the roadmap.
  impl_->planner->clearQuery();
  impl_->ss->getProblemDefinition()->clearSolutionPaths();
  return solve(*impl_->ss, impl_->seed, *impl_->field, request);
}

std::size_t RoadmapPlanner::milestones() const {
  std::lock_guard lock(impl_->mutex);
  if (auto prm = std::dynamic_pointer_cast<og::PRM>(impl_->planner)) return prm->milestoneCount();
  if (auto lazy = std::dynamic_pointer_cast<og::LazyPRM>(impl_->planner))
    return lazy->milestoneCount();
  return 0;
}

const CostField& RoadmapPlanner::field() const { return *impl_->field; }

}  // namespace regolith::planner
