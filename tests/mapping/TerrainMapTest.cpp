#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "MapFixtures.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {
namespace {

using fixtures::marsFrame;
using fixtures::smallMap;

TEST(TerrainMap, FusesAlongTheTrackAndRaisesConfidence) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 1}, {2, 0, 1}};
  obs.probabilities = {0.1f, 0.9f};
  obs.predictive_entropy = 0.325f;
  auto r = map.fuse(obs);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GT(r->cells_updated, 4);
  EXPECT_EQ(r->version, 1u);
  const auto s = map.snapshot();
  const Index on_track = *s->geometry().indexOf({1.1, 0.1});
  const Index far = *s->geometry().indexOf({8, 8});
  EXPECT_TRUE(s->observed(on_track));
  EXPECT_FALSE(s->observed(far));
  EXPECT_EQ(s->argmax(on_track), 1);
  EXPECT_GT(s->probability(on_track, 1), 0.5f);
  EXPECT_LT(s->epistemic(on_track), 1.0f);
  const float before = s->probability(on_track, 1);
  ASSERT_TRUE(map.fuse(obs).ok());
  EXPECT_GT(map.snapshot()->probability(on_track, 1), before)
      << "more agreeing evidence, more confident";
  EXPECT_NEAR(map.snapshot()->layer({LayerKind::kElevation},
                                    *cellsIn(s->geometry(), s->geometry().extent()))(
                  on_track.row, on_track.column),
              1.0f, 1e-5);
}

TEST(TerrainMap, SnapshotsAreImmutable) {
  auto map = smallMap();
  const auto before = map.snapshot();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 0}};
  obs.probabilities = {1.0f, 0.0f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const Index i = *before->geometry().indexOf({0.1, 0.1});
  EXPECT_FALSE(before->observed(i)) << "an old snapshot must not see later writes";
  EXPECT_TRUE(map.snapshot()->observed(i));
  EXPECT_EQ(before->version(), 0u);
}

TEST(TerrainMap, RejectsBadObservationsWithoutChangingTheMap) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 0}};
  obs.probabilities = {0.5f, 0.6f};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kInvalidArgument);
  obs.probabilities = {NAN, 1.0f};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kInvalidArgument);
  obs.probabilities = {0.5f, 0.5f, 0.0f};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kInvalidArgument);
  obs.probabilities = {0.5f, 0.5f};
  obs.track_m = {{500, 500, 0}};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kOutOfRange);
  obs.track_m = {{NAN, 0, 0}};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(map.snapshot()->version(), 0u);
  EXPECT_EQ(map.snapshot()->observedCells(), 0u);
}

TEST(TerrainMap, FootprintBoundCoversWhatFuseWrites) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{-5, -5, 0}, {0, -4, 0}, {4, 3, 0}};
  obs.probabilities = {0.5f, 0.5f};
  auto fused = map.fuse(obs);
  ASSERT_TRUE(fused.ok());
  const auto bound = footprintCellBound(obs.track_m, map.options().footprint_radius_m, 0.5);
  EXPECT_GE(bound, static_cast<std::uint64_t>(fused->cells_updated));
  EXPECT_LT(bound, 4u * static_cast<std::uint64_t>(fused->cells_updated));  // and not loose
  EXPECT_EQ(footprintCellBound({}, 0.75, 0.5), 0u);
}

// A 10 km x 10 km site at 0.25 m (40 000 x 40 000 cells): memory follows the ground driven.
TEST(TerrainMap, StorageIsSparseAndTiled) {
  GridGeometry g;
  g.origin_m = {-5000, -5000};
  g.resolution_m = 0.25;
  g.rows = g.columns = 40000;
  TerrainMap map(g, *GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                 ClassCatalogue::rockAndSand());
  EXPECT_EQ(map.storageBytes(), 0u);
  TerrainObservation obs;
  obs.probabilities = {0.3f, 0.7f};
  for (int i = 0; i <= 100; ++i) obs.track_m.emplace_back(i * 1.0, 0.0, 0.0);  // 100 m
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  // ~100 m x 1.5 m of footprint touches a row or two of 8-m tiles, not 1.6 G cells.
  EXPECT_LE(s->cells().tileCount(), 40u);
  EXPECT_LT(map.storageBytes(), 40u * 64 * 1024);
  EXPECT_TRUE(s->observed(*g.indexOf({50.0, 0.0})));
  EXPECT_FALSE(s->observed(*g.indexOf({-4000.0, 3000.0})));
  EXPECT_NEAR(s->epistemic(*g.indexOf({-4000.0, 3000.0})), 1.0f, 1e-6);
}

TEST(TerrainMap, SnapshotsShareTilesUntilAWriteCopiesOne) {
  auto map = smallMap();
  TerrainObservation a;
  a.track_m = {{-8, -8, 0}, {8, -8, 0}};
  a.probabilities = {0.9f, 0.1f};
  a.end_time_ns = 1'000'000'000'000;
  ASSERT_TRUE(map.fuse(a).ok());
  const auto before = map.snapshot();
  const Index cell = *before->geometry().indexOf({0, -8});
  const float p_before = before->probability(cell, 0);
  TerrainObservation b = a;
  b.probabilities = {0.1f, 0.9f};
  b.end_time_ns = a.end_time_ns + 30'000'000'000;  // 30 s later
  ASSERT_TRUE(map.fuse(b).ok());
  const auto after = map.snapshot();
  EXPECT_FLOAT_EQ(before->probability(cell, 0), p_before) << "an old snapshot changed";
  EXPECT_LT(after->probability(cell, 0), p_before);
  const CellRange one{cell.row, cell.column, 1, 1, {}};
  EXPECT_NEAR(after->layer({LayerKind::kLastUpdate}, one)(0, 0), 30.0f, 1e-3);
  EXPECT_NEAR(before->layer({LayerKind::kLastUpdate}, one)(0, 0), 0.0f, 1e-3);
  EXPECT_NEAR(after->layer({LayerKind::kObservationCount}, one)(0, 0), 2.0f, 1e-6);
  EXPECT_TRUE(std::isnan(after->layer({LayerKind::kClassifierEntropy}, {0, 39, 1, 1, {}})(0, 0)));
  // Risk-adjusted cost: mean + one standard deviation over the classes (rock 0.3, sand 2.0).
  float p[2];
  after->probabilities(cell, p);
  const float mean = p[0] * 0.3f + p[1] * 2.0f;
  const float var = p[0] * 0.09f + p[1] * 4.0f - mean * mean;
  EXPECT_NEAR(after->layer({LayerKind::kRiskCost}, one)(0, 0), mean + std::sqrt(var), 1e-5);
}

// Every layer kind over a range that is not tile-aligned and large enough to be extracted by
// several threads, against each cell's raw planes: absent tiles, unobserved cells in written
// tiles and three classes included.
TEST(TerrainMap, LayersMatchEachCellsEvidenceOnEveryPath) {
  GridGeometry g;
  g.resolution_m = 0.25;
  g.rows = g.columns = 1100;
  ClassCatalogue catalogue({{"rock", 0.3, false}, {"sand", 2.0, false}, {"water", 9.0, true}});
  CellStore cells(3, 0.5f);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0, 4);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      if ((r / CellStore::kTileSize + c / CellStore::kTileSize) % 7 == 3) continue;  // no tile
      if ((r * 31 + c) % 5 == 0) continue;  // unobserved cell in a written tile
      float* cell = cells.mutableCell({r, c});
      const auto at = [&](int p) -> float& { return cell[p * CellStore::kStride]; };
      at(CellStore::kCount) = 1 + (r + c) % 4;
      at(CellStore::kWeight) = 0.5f + u(rng);
      at(CellStore::kElevationSum) = u(rng);
      at(CellStore::kEntropySum) = u(rng);
      at(CellStore::kMutualInfoSum) = u(rng);
      at(CellStore::kLastUpdate) = u(rng) * 100;
      for (int k = 0; k < 3; ++k) at(CellStore::kAlpha + k) = 0.5f + u(rng);
    }
  }
  // A cell that is written but still unobserved (count 0) keeps the masking values.
  cells.mutableCell({600, 600});
  const MapSnapshot s(g, std::make_shared<GeoFrame>(marsFrame()), catalogue, 1,
                      std::make_shared<CellStore>(std::move(cells)));
  const std::vector<LayerRequest> requests = allLayers(3);
  const CellRange range{5, 7, 1090, 1081, {}};
  const auto layers = s.layers(requests, range);
  ASSERT_EQ(layers.size(), requests.size());
  const double costs[3] = {0.3, 2.0, 9.0};
  int checked = 0;
  for (int r = range.row0; r < range.row0 + range.rows; r += 3) {
    for (int c = range.column0; c < range.column0 + range.columns; c += 2) {
      const Index i{r, c};
      const auto plane = [&](int p) { return static_cast<double>(s.cells().get(i, p)); };
      const bool observed = plane(CellStore::kCount) > 0;
      double alpha[3], sum = 0;
      for (int k = 0; k < 3; ++k) sum += alpha[k] = plane(CellStore::kAlpha + k);
      double mean = 0, second = 0, entropy = 0;
      int best = 0;
      for (int k = 0; k < 3; ++k) {
        const double p = alpha[k] / sum;
        mean += p * costs[k], second += p * costs[k] * costs[k], entropy -= p * std::log(p);
        if (alpha[k] > alpha[best]) best = k;
      }
      const auto expected = [&](const LayerRequest& request) {
        switch (request.kind) {
          case LayerKind::kCost:
            return mean;
          case LayerKind::kRiskCost:
            return mean + std::sqrt(second - mean * mean);
          case LayerKind::kEntropy:
            return entropy;
          case LayerKind::kEpistemic:
            return 3 * 0.5 / sum;
          case LayerKind::kObservationCount:
            return plane(CellStore::kCount);
          case LayerKind::kArgmaxClass:
            return static_cast<double>(best);
          case LayerKind::kElevation:
            return plane(CellStore::kElevationSum) / plane(CellStore::kWeight);
          case LayerKind::kClassifierEntropy:
            return plane(CellStore::kEntropySum) / plane(CellStore::kCount);
          case LayerKind::kMutualInformation:
            return plane(CellStore::kMutualInfoSum) / plane(CellStore::kCount);
          case LayerKind::kLastUpdate:
            return plane(CellStore::kLastUpdate);
          case LayerKind::kNovelty:
            return plane(CellStore::kNovelWeight) / plane(CellStore::kWeight);
          case LayerKind::kClassProbability:
            return alpha[request.class_index] / sum;
        }
        return std::nan("");
      };
      for (std::size_t b = 0; b < requests.size(); ++b) {
        const float got = layers[b](r - range.row0, c - range.column0);
        const LayerKind kind = requests[b].kind;
        if (!observed) {
          if (kind == LayerKind::kObservationCount) {
            EXPECT_EQ(got, 0.f);
          } else if (kind == LayerKind::kEpistemic) {
            EXPECT_EQ(got, 1.f);
          } else {
            EXPECT_TRUE(std::isnan(got)) << s.layerName(requests[b]) << " at " << r << "," << c;
          }
          continue;
        }
        const double want = expected(requests[b]);
        ASSERT_NEAR(got, want, 2e-5 * std::max(1.0, std::abs(want)))
            << s.layerName(requests[b]) << " at " << r << "," << c;
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 100000);
  // One layer alone is the same as that layer among many.
  const Layer entropy_alone = s.layer({LayerKind::kEntropy}, range);
  EXPECT_TRUE(entropy_alone.cwiseEqual(layers[1]).count() + entropy_alone.array().isNaN().count() ==
              entropy_alone.size());
  // GDAL's order (north first, rows contiguous) holds the same values.
  for (std::size_t b : {std::size_t{0}, std::size_t{3}, requests.size() - 1}) {
    std::vector<float> north_up(static_cast<std::size_t>(range.rows) * range.columns);
    s.layerNorthUp(requests[b], range, north_up.data());
    int differ = 0;
    for (int r = 0; r < range.rows; ++r) {
      for (int c = 0; c < range.columns; ++c) {
        const float a = layers[b](r, c);
        const float n = north_up[static_cast<std::size_t>(range.rows - 1 - r) * range.columns + c];
        differ += !(a == n || (std::isnan(a) && std::isnan(n)));
      }
    }
    EXPECT_EQ(differ, 0) << s.layerName(requests[b]);
  }
}

}  // namespace
}  // namespace regolith::mapping
