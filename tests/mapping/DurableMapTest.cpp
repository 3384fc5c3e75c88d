// DurableMap: a batch goes to the store before the map, reopening replays it exactly, a reset
// clears both, and a failed write leaves both as they were.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "regolith/mapping/DurableMap.h"

namespace regolith::mapping {
namespace {

namespace fs = std::filesystem;

std::shared_ptr<TerrainMap> freshMap() {
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.5;
  g.rows = g.columns = 40;
  return std::make_shared<TerrainMap>(g, *GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                                      ClassCatalogue::rockAndSand());
}

// Every cell of the 40 x 40 grid.
const CellRange kAll{0, 0, 40, 40, {}};

// A drive east along y = y0 from x0, densely sampled (thinning has work to do).
MapStore::Entry drive(double x0, double y0, float p_rock, std::int64_t t_ns) {
  MapStore::Entry e;
  e.rover_id = "r";
  for (int i = 0; i <= 40; ++i) e.observation.track_m.emplace_back(x0 + 0.02 * i, y0, 0);
  e.observation.probabilities = {p_rock, 1 - p_rock};
  e.observation.predictive_entropy = 0.3f;
  e.observation.end_time_ns = t_ns;
  return e;
}

class DurableMapTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("regolith_durable_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
    fs::create_directories(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  DurableMapOptions durable() const {
    DurableMapOptions o;
    o.store_path = (dir_ / "map.sqlite").string();
    return o;
  }
  fs::path dir_;
};

TEST_F(DurableMapTest, FusesWhatTouchesTheGridAndReplaysItExactlyOnReopen) {
  Layer before;
  {
    auto map = DurableMap::open(freshMap(), durable());
    ASSERT_TRUE(map.ok()) << map.status();
    EXPECT_TRUE((*map)->durable());
    std::vector<MapStore::Entry> batch = {drive(0, 0, 0.9f, 1'000'000'000),
                                          drive(500, 500, 0.5f, 2'000'000'000),  // off the map
                                          drive(1, 2, 0.2f, 3'000'000'000)};
    auto cells = (*map)->fuseBatch(batch);
    ASSERT_TRUE(cells.ok()) << cells.status();
    EXPECT_GT((*cells)[0], 0);
    EXPECT_EQ((*cells)[1], 0);
    EXPECT_GT((*cells)[2], 0);
    EXPECT_LT(batch[0].observation.track_m.size(), 41u) << "the stored track is thinned";
    EXPECT_EQ(*(*map)->store()->count(), 2u) << "the off-map drive is not stored";
    before = (*map)->map()->snapshot()->layer({LayerKind::kClassProbability, 0}, kAll);
  }
  DurableMapReport report;
  auto reopened = DurableMap::open(freshMap(), durable(), &report);
  ASSERT_TRUE(reopened.ok()) << reopened.status();
  EXPECT_EQ(report.replayed, 2u);
  const Layer after =
      (*reopened)->map()->snapshot()->layer({LayerKind::kClassProbability, 0}, kAll);
  ASSERT_EQ(after.size(), before.size());
  EXPECT_TRUE(
      (after.array() == before.array() || (after.array().isNaN() && before.array().isNaN())).all());
}

TEST_F(DurableMapTest, ResetClearsStoreAndMapTogether) {
  auto map = DurableMap::open(freshMap(), durable());
  ASSERT_TRUE(map.ok());
  std::vector<MapStore::Entry> batch = {drive(0, 0, 0.9f, 1), drive(2, 2, 0.8f, 2)};
  ASSERT_TRUE((*map)->fuseBatch(batch).ok());
  const auto fused_version = (*map)->map()->snapshot()->version();
  auto reset = (*map)->reset();
  ASSERT_TRUE(reset.ok()) << reset.status();
  EXPECT_EQ(reset->observations_deleted, 2u);
  EXPECT_GT(reset->map_version, fused_version);
  EXPECT_EQ((*map)->resets(), 1u);
  EXPECT_EQ(*(*map)->store()->count(), 0u);
  const Layer count = (*map)->map()->snapshot()->layer({LayerKind::kObservationCount}, kAll);
  EXPECT_EQ(count.maxCoeff(), 0.f);
  DurableMapReport report;
  ASSERT_TRUE(DurableMap::open(freshMap(), durable(), &report).ok());
  EXPECT_EQ(report.replayed, 0u);
}

TEST_F(DurableMapTest, AFailedWriteFusesNothing) {
  auto options = durable();
  options.max_store_bytes = 1;  // the smallest cap (8 pages): the store fills as a disk would
  auto map = DurableMap::open(freshMap(), options);
  ASSERT_TRUE(map.ok()) << map.status();
  absl::Status failed;
  for (int i = 0; i < 10'000 && failed.ok(); ++i) {
    const auto version = (*map)->map()->snapshot()->version();
    const auto stored = *(*map)->store()->count();
    std::vector<MapStore::Entry> batch = {drive(-9 + (i % 30) * 0.5, 0, 0.9f, i + 1)};
    auto cells = (*map)->fuseBatch(batch);
    if (cells.ok()) continue;
    failed = cells.status();
    EXPECT_EQ((*map)->map()->snapshot()->version(), version) << "nothing fused";
    EXPECT_EQ(*(*map)->store()->count(), stored) << "nothing stored";
  }
  EXPECT_EQ(failed.code(), absl::StatusCode::kResourceExhausted) << failed;
}

TEST_F(DurableMapTest, InMemoryMapsFuseWithoutAStoreAndPriorErrorsNameTheFile) {
  auto map = DurableMap::open(freshMap(), {});
  ASSERT_TRUE(map.ok());
  EXPECT_FALSE((*map)->durable());
  std::vector<MapStore::Entry> batch = {drive(0, 0, 0.9f, 1)};
  auto cells = (*map)->fuseBatch(batch);
  ASSERT_TRUE(cells.ok());
  EXPECT_GT((*cells)[0], 0);

  DurableMapOptions bad;
  bad.prior_path = (dir_ / "no-such-prior.tif").string();
  const auto opened = DurableMap::open(freshMap(), bad);
  ASSERT_FALSE(opened.ok());
  EXPECT_NE(opened.status().message().find("no-such-prior.tif"), std::string::npos)
      << opened.status();
}

}  // namespace
}  // namespace regolith::mapping
