// The planner's stages: the refined grid route bounds every answer, any-angle refinement beats
// the grid's headings, and a provably optimal straight route needs no search.
#include <gtest/gtest.h>

#include <cmath>

#include "regolith/planner/RoutePlanner.h"

namespace regolith::planner {
namespace {

using mapping::CellStore;

// 40 m x 40 m at 0.25 m, every cell observed: firm ground (cost 0) where `firm(p)` holds, soft
// (cost 5) elsewhere; evidence 1000 : 1 so cells are nearly certain, except a 1-m patch in the
// north-east corner ten times surer still (the cheapest ground, so no route elsewhere is at
// the cheapest price).
template <typename F>
std::shared_ptr<const mapping::MapSnapshot> field(F&& firm) {
  mapping::GridGeometry g;
  g.origin_m = {-20, -20};
  g.resolution_m = 0.25;
  g.rows = g.columns = 160;
  auto cells = std::make_shared<CellStore>(2, 1.0f);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      float* cell = cells->mutableCell({r, c});
      cell[CellStore::kCount * CellStore::kStride] = cell[CellStore::kWeight * CellStore::kStride] = 1;
      const auto p = g.centreOf({r, c});
      const bool f = firm(p);
      const bool surest = p.x() > 19 && p.y() > 19;
      cell[CellStore::kAlpha * CellStore::kStride] = surest ? 10000.f : f ? 1000.f : 1.f;
      cell[(CellStore::kAlpha + 1) * CellStore::kStride] = f ? 1.f : 1000.f;
    }
  }
  auto frame = mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0);
  return std::make_shared<mapping::MapSnapshot>(
      g, std::make_shared<const mapping::GeoFrame>(*frame),
      mapping::ClassCatalogue({{"firm", 0.0}, {"soft", 5.0}}), 1, std::move(cells));
}

TEST(RouteStages, NoPlannerReturnsWorseThanTheGridRouteOnANarrowCheapTrack) {
  // A 1-m firm track bending through soft ground, priced with a risk weight: the cheap ground
  // is a narrow band, where sampling alone starves.
  auto snap = field([](const Position& p) {
    const bool leg1 = std::abs(p.y() + 15) < 0.5 && p.x() < 10;
    const bool leg2 = std::abs(p.x() - 10) < 0.5 && p.y() > -15.5;
    return leg1 || leg2;
  });
  auto f = CostField::build(snap, {5.0});
  ASSERT_TRUE(f.ok());
  const Position start(-18, -15), goal(10, 18);
  auto grid = gridOptimalRoute(*f, start, goal);
  ASSERT_TRUE(grid.ok());
  const double grid_cost = f->routeCost(*grid);
  for (auto kind : {PlannerKind::kInformedRrtStar, PlannerKind::kBitStar, PlannerKind::kRrtConnect}) {
    PlanRequest req;
    req.start = start, req.goal = goal, req.planner = kind, req.time_budget_s = 0.3;
    auto route = planRoute(*f, req);
    ASSERT_TRUE(route.ok()) << plannerName(kind) << ": " << route.status();
    EXPECT_LE(route->stats.cost, grid_cost * (1 + 1e-9)) << plannerName(kind);
    EXPECT_NEAR(route->grid_optimal_cost, grid_cost, 1e-9 * grid_cost);
    EXPECT_LE(route->ratio_to_grid_optimum, 1 + 1e-9);
    EXPECT_FALSE(route->stats.crosses_obstacle);
    EXPECT_TRUE(route->stage == "grid" || route->stage == "planner") << route->stage;
    // Along the track: the route's length is the track's (~61 m), not the 42-m diagonal.
    EXPECT_GT(route->stats.length_m, 55) << plannerName(kind);
  }
}

TEST(RouteStages, AnyAngleRefinementBeatsTheGridsHeadings) {
  // Firm ground except a soft strip along the western edge (so no single price holds): a
  // heading of ~18 degrees, which the grid's 16 headings cannot follow.
  auto snap = field([](const Position& p) { return p.x() > -19; });
  auto f = CostField::build(snap, {});
  ASSERT_TRUE(f.ok());
  const Position start(-15, -10), goal(15, 0);
  PlanRequest req;
  req.start = start, req.goal = goal, req.time_budget_s = 0.2;
  auto route = planRoute(*f, req);
  ASSERT_TRUE(route.ok()) << route.status();
  const double straight = f->segmentCost(start, goal);
  EXPECT_LT(route->stats.cost, route->grid_optimal_cost * 0.999) << "no better than the grid";
  EXPECT_LE(route->stats.cost, straight * (1 + 1e-6));
}

TEST(RouteStages, AStraightRouteAtTheCheapestPriceIsAnsweredDirectly) {
  // Unobserved ground of one price everywhere: the straight segment is optimal.
  mapping::GridGeometry g;
  g.origin_m = {-20, -20};
  g.resolution_m = 0.25;
  g.rows = g.columns = 160;
  auto frame = mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0);
  auto snap = std::make_shared<mapping::MapSnapshot>(
      g, std::make_shared<const mapping::GeoFrame>(*frame),
      mapping::ClassCatalogue({{"firm", 0.0}, {"soft", 5.0}}), 1,
      std::make_shared<CellStore>(2, 1.0f));
  auto f = CostField::build(snap, {2.0});
  ASSERT_TRUE(f.ok());
  EXPECT_DOUBLE_EQ(f->minCostPerMetre(), 1 + 2.5 + 2.0);  // the prior's mean cost and lambda
  PlanRequest req;
  req.start = {-18, -17}, req.goal = {17, 12}, req.time_budget_s = 1;
  auto route = planRoute(*f, req);
  ASSERT_TRUE(route.ok()) << route.status();
  EXPECT_EQ(route->stage, "direct");
  ASSERT_EQ(route->waypoints.size(), 2u);
  EXPECT_DOUBLE_EQ(route->grid_optimal_cost, route->stats.cost);
  EXPECT_LT(route->planning_time_s, 0.5) << "answered without spending the budget";
}

}  // namespace
}  // namespace regolith::planner
