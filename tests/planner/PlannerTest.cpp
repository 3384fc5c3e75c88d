#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <cstdlib>
#include <random>

#include "regolith/mapping/TerrainMap.h"
#include "regolith/planner/RoutePlanner.h"

namespace regolith::planner {
namespace {

// Planning budgets scale with $REGOLITH_TEST_TIME_SCALE; by default 4 under AddressSanitizer,
// which slows planning down about that much, and 1 otherwise.
double budget(double seconds) {
#if defined(__SANITIZE_ADDRESS__)
  double fallback = 4;
#else
  double fallback = 1;
#endif
  const char* scale = std::getenv("REGOLITH_TEST_TIME_SCALE");
  return seconds * (scale ? std::max(1.0, std::atof(scale)) : fallback);
}

using mapping::ClassCatalogue;
using mapping::GridGeometry;
using mapping::Index;
using mapping::MapSnapshot;

// A 20 m x 20 m snapshot where every cell is observed as class 0, except the cells inside
// `block` which get `block_alpha` and novelty share `block_novelty`.
std::shared_ptr<const MapSnapshot> snapshotWithBlock(ClassCatalogue catalogue,
                                                     const mapping::Region& block,
                                                     std::vector<float> block_alpha,
                                                     float block_novelty = 0) {
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.25;
  g.rows = g.columns = 80;
  const int K = catalogue.size();
  auto cells = std::make_shared<mapping::CellStore>(K, 1.0f);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const auto p = g.centreOf({r, c});
      const bool in_block =
          (p.array() >= block.min.array()).all() && (p.array() <= block.max.array()).all();
      float* cell = cells->mutableCell({r, c});
      cell[mapping::CellStore::kCount * mapping::CellStore::kStride] = 1;
      cell[mapping::CellStore::kWeight * mapping::CellStore::kStride] = 1;
      cell[mapping::CellStore::kNovelWeight * mapping::CellStore::kStride] =
          in_block ? block_novelty : 0.f;
      for (int k = 0; k < K; ++k) {
        cell[(mapping::CellStore::kAlpha + k) * mapping::CellStore::kStride] =
            in_block ? block_alpha[k] : (k == 0 ? 1000.f : 1.f);
      }
    }
  }
  auto frame = mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0);
  return std::make_shared<MapSnapshot>(g, std::make_shared<const mapping::GeoFrame>(*frame),
                                       std::move(catalogue), 1, std::move(cells));
}

const mapping::Region kBlock{{-3, -6}, {3, 6}};

bool anyWaypointSegmentInside(const std::vector<Position>& route, const mapping::Region& r) {
  for (std::size_t i = 1; i < route.size(); ++i) {
    for (int s = 0; s <= 20; ++s) {
      const Position p = route[i - 1] + (route[i] - route[i - 1]) * (s / 20.0);
      if ((p.array() > r.min.array() + 0.3).all() && (p.array() < r.max.array() - 0.3).all())
        return true;
    }
  }
  return false;
}

TEST(CostField, CostsFollowTheCatalogueAndUncertainty) {
  const auto snap =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"soft", 5.0}}), kBlock, {1, 1});
  auto field = CostField::build(snap, {2.0});
  ASSERT_TRUE(field.ok());
  EXPECT_NEAR(field->costAt({0, 0}), 2.5 + 2.0, 1e-4);  // p = (0.5, 0.5): cost 2.5, U = 1
  EXPECT_LT(field->costAt({-8, 0}), 0.5);
  // 1 m at the base cost on firm ground, far from the block.
  EXPECT_NEAR(field->segmentCost({-9, 0}, {-8, 0}), 1.0 + field->costAt({-8.5, 0}), 1e-3);
  EXPECT_EQ(CostField::build(snap, {-1.0}).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(CostField, CvarPricesTheWorstTailOfTheCellsCostDistribution) {
  const std::vector<double> p = {0.9, 0.1}, costs = {0.0, 10.0};
  EXPECT_NEAR(conditionalValueAtRisk(p, costs, 1.0), 1.0, 1e-12);  // the mean
  EXPECT_NEAR(conditionalValueAtRisk(p, costs, 0.1), 10.0, 1e-12);
  EXPECT_NEAR(conditionalValueAtRisk(p, costs, 0.5), 2.0, 1e-12);
  // A cell that is probably firm but possibly soft costs more under CVaR than on average.
  const auto snap =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"soft", 5.0}}), kBlock, {9, 1});
  auto mean = CostField::build(snap, {});
  CostOptions o;
  o.cvar_alpha = 0.2;
  auto cvar = CostField::build(snap, o);
  ASSERT_TRUE(mean.ok() && cvar.ok());
  EXPECT_NEAR(mean->costAt({0, 0}), 0.5, 1e-4);
  EXPECT_NEAR(cvar->costAt({0, 0}), 2.5, 1e-4);  // (0.1 * 5 + 0.1 * 0) / 0.2
  o.cvar_alpha = 1.5;
  EXPECT_EQ(CostField::build(snap, o).status().code(), absl::StatusCode::kInvalidArgument);
}

// Ground the classifier called firm with confidence, but from windows it flagged as novel
// terrain: priced as never-observed ground by default, from its evidence when trusted.
TEST(CostField, NovelCellsArePricedAsUnknownGroundUnlessTrusted) {
  const ClassCatalogue catalogue({{"firm", 0.0}, {"soft", 5.0}});
  const auto novel = snapshotWithBlock(catalogue, kBlock, {1000, 1}, /*block_novelty=*/0.8f);
  CostOptions o;
  o.risk_weight = 2.0;
  auto as_unknown = CostField::build(novel, o);
  ASSERT_TRUE(as_unknown.ok()) << as_unknown.status();
  EXPECT_NEAR(as_unknown->costAt({0, 0}), 2.5 + 2.0, 1e-4) << "catalogue mean, U = 1";
  EXPECT_LT(as_unknown->costAt({-8, 0}), 0.1) << "known ground outside the block";
  const auto through = as_unknown->evaluate({{-8, 0}, {8, 0}});
  EXPECT_NEAR(through.unknown_fraction, 6.0 / 16.0, 0.03);
  EXPECT_NEAR(through.max_uncertainty, 1.0, 1e-6);

  o.novel_cells = NovelCellPolicy::kTrust;
  auto trusted = CostField::build(novel, o);
  ASSERT_TRUE(trusted.ok());
  EXPECT_LT(trusted->costAt({0, 0}), 0.1);
  EXPECT_EQ(trusted->evaluate({{-8, 0}, {8, 0}}).unknown_fraction, 0.0);

  // Under a share threshold above the cells' novelty they are ordinary ground.
  o.novel_cells = NovelCellPolicy::kAsUnknown;
  o.novelty_share = 0.9;
  EXPECT_LT(CostField::build(novel, o)->costAt({0, 0}), 0.1);
  // Unknown ground forbidden: so is novel ground.
  o.novelty_share = 0.5;
  o.unknown_cells = UnknownCellPolicy::kForbidden;
  auto forbidden = CostField::build(novel, o);
  EXPECT_FALSE(forbidden->traversable(Position{0, 0}));
  EXPECT_TRUE(forbidden->traversable(Position{-8, 0}));
  o.novelty_share = 0;
  const auto bad = CostField::build(novel, o).status();
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("novelty_share"), std::string::npos) << bad;
}

// Every cell of a map with observed cells, a prior map under part of it, and tiles never
// written, priced as the cell-by-cell definition says: observed cells by their posterior,
// the others by their prior with maximal uncertainty, lethal argmax cells blocked.
TEST(CostField, PricesEveryCellFromItsEvidenceObservedOrNot) {
  GridGeometry g;
  g.origin_m = {-20, -20};
  g.resolution_m = 0.25;
  g.rows = g.columns = 160;  // 5 x 5 tiles
  ClassCatalogue catalogue({{"rock", 0.3, false}, {"sand", 2.0, false}, {"water", 5.0, true}});
  auto frame = mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0);
  mapping::TerrainMap map(g, *frame, catalogue);
  std::vector<mapping::Layer> prior(3, mapping::Layer::Constant(g.rows, g.columns, NAN));
  for (int r = 0; r < 64; ++r) {
    for (int c = 0; c < 96; ++c) {
      const float water = 0.1f + 0.6f * static_cast<float>((r + c) % 7) / 7;
      prior[0](r, c) = 0.9f - water, prior[1](r, c) = 0.1f, prior[2](r, c) = water;
    }
  }
  ASSERT_TRUE(map.setPrior(prior, 2.0f).ok());
  for (int leg = 0; leg < 6; ++leg) {
    mapping::TerrainObservation obs;
    obs.track_m = {{-18.0 + leg * 2, -18, 0}, {-18.0 + leg * 2, 5, 0}};
    obs.probabilities = leg % 3 == 0   ? std::vector<float>{0.1f, 0.2f, 0.7f}
                        : leg % 3 == 1 ? std::vector<float>{0.6f, 0.3f, 0.1f}
                                       : std::vector<float>{0.2f, 0.7f, 0.1f};
    obs.predictive_entropy = 0.4f;
    ASSERT_TRUE(map.fuse(obs).ok());
  }
  const auto snap = map.snapshot();
  const std::vector<double> costs = {0.3, 2.0, 5.0};
  int observed = 0, prior_cells = 0;
  for (const auto policy : {UnknownCellPolicy::kPrior, UnknownCellPolicy::kForbidden}) {
    for (const double alpha : {0.0, 0.3}) {
      CostOptions o;
      o.risk_weight = 1.5;
      o.unknown_cells = policy;
      o.cvar_alpha = alpha;
      auto field = CostField::build(snap, o);
      ASSERT_TRUE(field.ok()) << field.status();
      for (int r = 0; r < g.rows; ++r) {
        for (int c = 0; c < g.columns; ++c) {
          const Index i{r, c};
          const bool seen = snap->observed(i);
          observed += seen;
          prior_cells += !seen && r < 64 && c < 96;
          const double u = seen ? std::clamp(snap->entropy(i) / std::log(3.0), 0.0, 1.0) : 1.0;
          double priced = snap->expectedCost(i);
          if (alpha > 0) {
            float pf[3];
            snap->probabilities(i, pf);
            priced = conditionalValueAtRisk({pf[0], pf[1], pf[2]}, costs, alpha);
          }
          const bool blocked =
              (seen && snap->argmax(i) == 2) || (!seen && policy == UnknownCellPolicy::kForbidden);
          ASSERT_EQ(field->traversable(i), !blocked) << r << "," << c;
          ASSERT_NEAR(field->cellCost(i), priced + 1.5 * u, 1e-5) << r << "," << c;
        }
      }
    }
  }
  EXPECT_GT(observed, 4 * 500);  // each pass counts them again
  EXPECT_GT(prior_cells, 4 * 3000);
}

TEST(RoutePlanner, AvoidsAHighCostBlock) {
  const auto snap =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"soft", 5.0}}), kBlock, {1, 1000});
  auto field = CostField::build(snap, {});
  ASSERT_TRUE(field.ok());
  PlanRequest req;
  req.start = {-8, 0};
  req.goal = {8, 0};
  req.time_budget_s = budget(1.0);
  auto route = planRoute(*field, req);
  ASSERT_TRUE(route.ok()) << route.status();
  EXPECT_TRUE(route->exact);
  EXPECT_FALSE(anyWaypointSegmentInside(route->waypoints, kBlock))
      << "route cuts through the costly block";
  EXPECT_LT(route->stats.class_mass[1], 0.15);
  EXPECT_GT(route->stats.length_m, 17.0);  // a detour, longer than the 16 m straight line
  EXPECT_LT(route->ratio_to_grid_optimum, 1.3);
  EXPECT_GT(route->ratio_to_grid_optimum, 0.9);
  EXPECT_NEAR((route->waypoints.back() - req.goal).norm(), 0, 1e-9);

  auto grid = gridOptimalRoute(*field, req.start, req.goal);
  ASSERT_TRUE(grid.ok());
  EXPECT_FALSE(anyWaypointSegmentInside(*grid, kBlock));
}

TEST(RoutePlanner, RiskWeightSteersAroundUncertainTerrain) {
  // Equal class costs: the block differs only in being uncertain (p = 0.5 / 0.5).
  const auto snap = snapshotWithBlock(ClassCatalogue({{"a", 0.5}, {"b", 0.5}}), kBlock, {1, 1});
  PlanRequest req;
  req.start = {-8, 0};
  req.goal = {8, 0};
  req.time_budget_s = budget(1.0);
  auto bold = planRoute(*CostField::build(snap, {0.0}), req);
  auto cautious = planRoute(*CostField::build(snap, {5.0}), req);
  ASSERT_TRUE(bold.ok() && cautious.ok());
  EXPECT_GT(bold->stats.mean_uncertainty, 0.2)
      << "with lambda = 0 the straight route crosses the block";
  EXPECT_LT(cautious->stats.mean_uncertainty, 0.1) << "with lambda = 5 the route avoids it";
  EXPECT_FALSE(anyWaypointSegmentInside(cautious->waypoints, kBlock));
}

class EveryPlanner : public ::testing::TestWithParam<std::string> {};

TEST_P(EveryPlanner, NeverCrossesALethalCell) {
  const auto snap =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"cliff", 0.0, true}}), kBlock, {1, 1000});
  auto field = CostField::build(snap, {});
  ASSERT_TRUE(field.ok());
  PlanRequest req;
  req.start = {-8, 0};
  req.goal = {8, 0};
  req.planner = *plannerFromName(GetParam());
  req.time_budget_s = budget(0.5);
  auto route = planRoute(*field, req);
  ASSERT_TRUE(route.ok()) << GetParam() << ": " << route.status();
  EXPECT_FALSE(route->stats.crosses_obstacle) << GetParam();
  EXPECT_TRUE(std::isfinite(route->stats.cost));
  EXPECT_GE(route->ratio_to_grid_optimum, 0.9);
}

TEST_P(EveryPlanner, StartEqualsGoalIsAZeroLengthRoute) {
  const auto snap =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"cliff", 0.0, true}}), kBlock, {1, 1000});
  auto field = CostField::build(snap, {2.0});
  ASSERT_TRUE(field.ok());
  PlanRequest req;
  req.start = req.goal = {-8, 0};
  req.planner = *plannerFromName(GetParam());
  req.time_budget_s = budget(0.2);
  auto route = planRoute(*field, req);
  ASSERT_TRUE(route.ok()) << GetParam() << ": " << route.status();
  EXPECT_EQ(route->stats.length_m, 0);
  EXPECT_EQ(route->stats.cost, 0);
  EXPECT_EQ(route->grid_optimal_cost, 0);
  EXPECT_EQ(route->ratio_to_grid_optimum, 1);
  // Start and goal in one cell: the straight segment, never more than the grid's answer.
  req.goal = {-7.9, 0.05};
  route = planRoute(*field, req);
  ASSERT_TRUE(route.ok()) << GetParam() << ": " << route.status();
  EXPECT_NEAR(route->grid_optimal_cost, field->routeCost({req.start, req.goal}), 1e-9);
  EXPECT_LE(route->ratio_to_grid_optimum, 1 + 1e-9) << GetParam();
}

INSTANTIATE_TEST_SUITE_P(Planners, EveryPlanner, ::testing::ValuesIn(plannerNames()),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (char& c : n) {
                             if (!std::isalnum(static_cast<unsigned char>(c))) c = '_';
                           }
                           return n;
                         });

TEST(RoadmapPlanner, ReusesItsRoadmapAcrossQueries) {
  const auto snap =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"soft", 5.0}}), kBlock, {1, 1000});
  auto field = std::make_shared<const CostField>(*CostField::build(snap, {}));
  RoadmapPlanner roadmap(field, PlannerKind::kPrmStar);
  PlanRequest req;
  req.planner = PlannerKind::kPrmStar;
  req.start = {-8, 0};
  req.goal = {8, 0};
  req.time_budget_s = budget(0.3);
  auto first = roadmap.plan(req);
  ASSERT_TRUE(first.ok()) << first.status();
  const auto after_first = roadmap.milestones();
  EXPECT_GT(after_first, 10u);
  req.start = {-8, -8};
  req.goal = {8, 8};
  auto second = roadmap.plan(req);
  ASSERT_TRUE(second.ok()) << second.status();
  EXPECT_GT(roadmap.milestones(), after_first) << "the second query grows the same roadmap";
  EXPECT_NEAR((second->waypoints.front() - req.start).norm(), 0, 1e-9);
  EXPECT_NEAR((second->waypoints.back() - req.goal).norm(), 0, 1e-9);
  EXPECT_FALSE(second->stats.crosses_obstacle);
  req.planner = PlannerKind::kRrtStar;
  EXPECT_EQ(roadmap.plan(req).status().code(), absl::StatusCode::kInvalidArgument);
}

TEST(RoutePlanner, BadRequestsGetSpecificErrors) {
  const auto snap =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"cliff", 0.0, true}}), kBlock, {1, 1000});
  auto field = CostField::build(snap, {});
  PlanRequest req;
  req.start = {-8, 0};
  req.goal = {50, 0};
  EXPECT_EQ(planRoute(*field, req).status().code(), absl::StatusCode::kOutOfRange);
  req.goal = {0, 0};  // inside the lethal block
  EXPECT_EQ(planRoute(*field, req).status().code(), absl::StatusCode::kFailedPrecondition);
  req.goal = {8, 0};
  req.time_budget_s = 0;
  EXPECT_EQ(planRoute(*field, req).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(plannerFromName("a-star-ish").status().code(), absl::StatusCode::kNotFound);
  // A wall across the whole map makes the goal unreachable.
  const auto walled = snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"cliff", 0.0, true}}),
                                        {{-1, -11}, {1, 11}}, {1, 1000});
  auto wf = CostField::build(walled, {});
  EXPECT_EQ(gridOptimalRoute(*wf, {-8, 0}, {8, 0}).status().code(), absl::StatusCode::kNotFound);
}

}  // namespace
}  // namespace regolith::planner

namespace regolith::planner {
namespace {

TEST(GridOptimalRoute, NoDiagonalSqueezeBetweenTwoLethalCorners) {
  // Lethal cells in a checkerboard pair around (0, 0): the cells [-0.25, 0) x [0, 0.25) and
  // [0, 0.25) x [-0.25, 0) touch only at the origin. A diagonal step through that corner would
  // pass between them; the route must go round instead.
  const mapping::Region a{{-0.2, 0.05}, {-0.05, 0.2}}, b{{0.05, -0.2}, {0.2, -0.05}};
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.25;
  g.rows = g.columns = 80;
  auto snap =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"cliff", 0.0, true}}), a, {1, 1000});
  // Add the second block by hand.
  auto cells = std::make_shared<mapping::CellStore>(snap->cells());
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const auto p = g.centreOf({r, c});
      if ((p.array() >= b.min.array()).all() && (p.array() <= b.max.array()).all()) {
        float* cell = cells->mutableCell({r, c});
        cell[mapping::CellStore::kAlpha * mapping::CellStore::kStride] = 1;
        cell[(mapping::CellStore::kAlpha + 1) * mapping::CellStore::kStride] = 1000;
      }
    }
  }
  auto two =
      std::make_shared<MapSnapshot>(g, std::make_shared<const mapping::GeoFrame>(snap->frame()),
                                    snap->catalogue(), 2, std::move(cells));
  auto field = CostField::build(two, {});
  ASSERT_TRUE(field.ok());
  ASSERT_FALSE(field->traversable(Position{-0.1, 0.1}));
  ASSERT_FALSE(field->traversable(Position{0.1, -0.1}));
  // From the south-west free cell to the north-east free cell of the 2 x 2 block.
  auto route = gridOptimalRoute(*field, {-0.125, -0.125}, {0.125, 0.125});
  ASSERT_TRUE(route.ok()) << route.status();
  // The diagonal through the corner is 0.35 m; any way round the two cells is longer.
  EXPECT_GT(field->evaluate(*route).length_m, 0.6) << "stepped straight through the shared corner";
  EXPECT_FALSE(field->evaluate(*route).crosses_obstacle);
  // No straight segment may squeeze through that corner either, in either direction.
  for (const auto& [from, to] : {std::pair<Position, Position>{{-0.125, -0.125}, {0.125, 0.125}},
                                 {{0.125, 0.125}, {-0.125, -0.125}}}) {
    EXPECT_TRUE(field->firstBlockedFraction(from, to).has_value());
    EXPECT_TRUE(std::isinf(field->segmentCost(from, to)));
  }
}

// The route cost is the exact line integral: against a brute-force integral with 200 000 samples
// per segment, random segments agree to 1e-4 relative (quarter-cell sampling was off by up to a
// few per cent where a segment clips a costly cell).
TEST(CostField, SegmentCostIsTheExactLineIntegral) {
  const auto snap = snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"soft", 5.0}}),
                                      {{-3.1, -2.05}, {2.9, 4.3}}, {1, 9});
  auto field = CostField::build(snap, {1.5});
  ASSERT_TRUE(field.ok());
  std::mt19937_64 rng(11);
  std::uniform_real_distribution<double> u(-9.9, 9.9);
  double worst = 0;
  for (int k = 0; k < 40; ++k) {
    const Position a{u(rng), u(rng)}, b{u(rng), u(rng)};
    constexpr int kSamples = 200000;
    double brute = 0;
    for (int i = 0; i < kSamples; ++i) {
      brute += 1.0 + field->costAt(a + (b - a) * ((i + 0.5) / kSamples));
    }
    brute *= (b - a).norm() / kSamples;
    worst = std::max(worst, std::abs(field->segmentCost(a, b) - brute) / brute);
  }
  EXPECT_LT(worst, 1e-4);
  // The same in both directions, end points on cell boundaries included (a roadmap edge is
  // checked one way and travelled the other): a free segment ending on a lethal block's edge.
  const auto lethal =
      snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"cliff", 0.0, true}}), kBlock, {1, 1000});
  auto walls = CostField::build(lethal, {});
  ASSERT_TRUE(walls.ok());
  for (const auto& [a, b] :
       std::vector<std::pair<Position, Position>>{{{-2.5, -6.0}, {-2.0, -6.5}},
                                                  {{-2.5, -6.0}, {-2.5, -6.0 - 1e-15}},
                                                  {{-8, -6}, {8, -6}},
                                                  {{-3.0, -7.0}, {-4.0, -6.0}}}) {
    EXPECT_EQ(walls->firstBlockedFraction(a, b).has_value(),
              walls->firstBlockedFraction(b, a).has_value())
        << a.transpose() << " -> " << b.transpose();
    EXPECT_EQ(std::isfinite(walls->segmentCost(a, b)), std::isfinite(walls->segmentCost(b, a)));
  }
  EXPECT_FALSE(walls->firstBlockedFraction({-8, -6.5}, {8, -6.5}).has_value());
  EXPECT_TRUE(walls->firstBlockedFraction({-8, -5.5}, {8, -5.5}).has_value());
  // Along a cell boundary and through a corner: the pieces still add up to the length.
  const auto st = field->evaluate({{-5, 0}, {5, 0}, {0, 5}});
  EXPECT_NEAR(st.length_m, 10 + std::hypot(5, 5), 1e-9);
}

TEST(CostField, ExactTraversalCatchesACornerClip) {
  // One lethal cell [0, 0.25)^2; the lines x + y = 0.49 and 0.51 pass ~7 mm inside and outside
  // its north-east corner: a 1.4-cm chord that sampling every quarter cell would miss.
  const auto snap = snapshotWithBlock(ClassCatalogue({{"firm", 0.0}, {"cliff", 0.0, true}}),
                                      {{0.05, 0.05}, {0.2, 0.2}}, {1, 1000});
  auto field = CostField::build(snap, {});
  ASSERT_TRUE(field.ok());
  const auto cell = *field->geometry().indexOf({0.1, 0.1});  // the 0.25-m cell [0, 0.25)^2
  ASSERT_FALSE(field->traversable(field->geometry().centreOf(cell)));
  EXPECT_TRUE(field->firstBlockedFraction({-1.0, 1.49}, {1.49, -1.0}).has_value());
  EXPECT_FALSE(field->firstBlockedFraction({-1.0, 1.51}, {1.51, -1.0}).has_value());
  EXPECT_FALSE(field->firstBlockedFraction({1.0, 1.0}, {1.0, 1.0}).has_value()) << "a point";
}

}  // namespace
}  // namespace regolith::planner
