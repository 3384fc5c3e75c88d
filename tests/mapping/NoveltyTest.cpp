// The novelty layer: the share of a cell's fused evidence that came from estimates flagged novel,
// kept through the durable store (and its schema upgrade) and through GeoTIFF snapshots.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cmath>
#include <filesystem>

#include "../ScratchDir.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/MapStore.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::mapping {
namespace {
namespace fs = std::filesystem;

TerrainMap novelTestMap() {
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.5;
  g.rows = g.columns = 40;
  return TerrainMap(g, *GeoFrame::siteCentred("site", "IAU_2015:49900", 18.4447, 77.4508),
                    ClassCatalogue::rockAndSand());
}

TerrainObservation along(double y, bool novel, float entropy = 0.2f) {
  TerrainObservation o;
  o.track_m = {{-5, y, 0}, {5, y, 0}};
  o.probabilities = {0.8f, 0.2f};
  o.predictive_entropy = entropy;
  o.novel = novel;
  return o;
}

const regolith::testing::ScratchDir kScratch("regolith-novelty");

fs::path scratch(const std::string& name) { return kScratch / name; }

TEST(NoveltyLayer, IsTheShareOfFusedWeightFlaggedNovel) {
  auto map = novelTestMap();
  ASSERT_TRUE(map.fuse(along(0, /*novel=*/false)).ok());
  const Index centre = *map.geometry().indexOf({0.1, 0.1});
  const Index far = *map.geometry().indexOf({0.1, 8.1});
  const CellRange all = *cellsIn(map.geometry(), map.geometry().extent());
  auto s = map.snapshot();
  EXPECT_EQ(s->layer({LayerKind::kNovelty}, all)(centre.row, centre.column), 0.f);
  EXPECT_TRUE(std::isnan(s->layer({LayerKind::kNovelty}, all)(far.row, far.column)))
      << "never-observed cells have no novelty";

  // The same track, twice more, flagged novel: two of three equal weights.
  ASSERT_TRUE(map.fuse(along(0, true)).ok());
  ASSERT_TRUE(map.fuse(along(0, true)).ok());
  s = map.snapshot();
  EXPECT_NEAR(s->layer({LayerKind::kNovelty}, all)(centre.row, centre.column), 2.0 / 3, 1e-5);
  EXPECT_EQ(layerKindName(LayerKind::kNovelty), "novelty");
}

TEST(NoveltyLayer, SurvivesTheStoreAndASnapshotExport) {
  const auto db = scratch("map.db");
  fs::remove(db);
  auto map = novelTestMap();
  {
    auto store = MapStore::open(db.string());
    ASSERT_TRUE(store.ok()) << store.status();
    for (bool novel : {true, false, true, true}) {
      const auto o = along(0, novel);
      ASSERT_TRUE(map.fuse(o).ok());
      ASSERT_TRUE((*store)->append("rover", o).ok());
    }
  }
  const CellRange all = *cellsIn(map.geometry(), map.geometry().extent());
  const Layer expected = map.snapshot()->layer({LayerKind::kNovelty}, all);
  auto replayed = novelTestMap();
  auto store = MapStore::open(db.string());
  ASSERT_TRUE(store.ok());
  ASSERT_EQ(*(*store)->replay(replayed), 4u);
  const Layer got = replayed.snapshot()->layer({LayerKind::kNovelty}, all);
  ASSERT_TRUE((got.array().isNaN() == expected.array().isNaN()).all());
  EXPECT_LT((got - expected)
                .unaryExpr([](float v) { return std::isnan(v) ? 0.f : v; })
                .cwiseAbs()
                .maxCoeff(),
            1e-6f);
  const Index centre = *map.geometry().indexOf({0.1, 0.1});
  EXPECT_NEAR(got(centre.row, centre.column), 0.75, 1e-5);

  // A snapshot export carries the band and reading it back restores the layer.
  const auto tif = scratch("snapshot.tif").string();
  ASSERT_TRUE(writeGeoTiff(tif, *map.snapshot(), map.geometry().extent(), {}).ok());
  auto back = readSnapshotGeoTiff(tif);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_NEAR((*back)->layer({LayerKind::kNovelty}, all)(centre.row, centre.column), 0.75, 1e-5);
}

TEST(MapStore, UpgradesASchemaOneStoreInPlaceAndKeepsItsObservations) {
  const auto db = scratch("schema1.db");
  fs::remove(db);
  {  // A store as schema 1 wrote it: no novel column.
    sqlite3* raw = nullptr;
    ASSERT_EQ(sqlite3_open(db.c_str(), &raw), SQLITE_OK);
    const auto o = along(0, false);
    std::vector<double> track;
    for (const auto& p : o.track_m) track.insert(track.end(), {p.x(), p.y(), p.z()});
    ASSERT_EQ(sqlite3_exec(raw,
                           "CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
                           "INSERT INTO meta VALUES ('schema_version', '1');"
                           "CREATE TABLE observations (id INTEGER PRIMARY KEY AUTOINCREMENT,"
                           " rover_id TEXT NOT NULL, end_time_ns INTEGER NOT NULL,"
                           " predictive_entropy REAL NOT NULL, mutual_information REAL NOT NULL,"
                           " probabilities BLOB NOT NULL, track BLOB NOT NULL);",
                           nullptr, nullptr, nullptr),
              SQLITE_OK);
    sqlite3_stmt* put = nullptr;
    ASSERT_EQ(sqlite3_prepare_v2(raw,
                                 "INSERT INTO observations (rover_id, end_time_ns, "
                                 "predictive_entropy, mutual_information, probabilities, track) "
                                 "VALUES ('old', 0, 0.2, 0, ?, ?)",
                                 -1, &put, nullptr),
              SQLITE_OK);
    sqlite3_bind_blob(put, 1, o.probabilities.data(), 2 * sizeof(float), SQLITE_TRANSIENT);
    sqlite3_bind_blob(put, 2, track.data(), static_cast<int>(track.size() * sizeof(double)),
                      SQLITE_TRANSIENT);
    ASSERT_EQ(sqlite3_step(put), SQLITE_DONE);
    sqlite3_finalize(put);
    sqlite3_close(raw);
  }
  auto store = MapStore::open(db.string());
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->count(), 1u);
  ASSERT_TRUE((*store)->append("new", along(0, true)).ok());
  auto map = novelTestMap();
  ASSERT_EQ(*(*store)->replay(map), 2u);
  const Index centre = *map.geometry().indexOf({0.1, 0.1});
  const CellRange all = *cellsIn(map.geometry(), map.geometry().extent());
  EXPECT_NEAR(map.snapshot()->layer({LayerKind::kNovelty}, all)(centre.row, centre.column), 0.5,
              1e-5)
      << "the old observation counts as not novel, the new one as novel";
  store->reset();
  auto again = MapStore::open(db.string());  // now schema 2: opens as is
  ASSERT_TRUE(again.ok()) << again.status();
  EXPECT_EQ(*(*again)->count(), 2u);
}

}  // namespace
}  // namespace regolith::mapping
