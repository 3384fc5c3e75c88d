// SnapshotLibrary: names that cannot leave the folder, save / load round trips, no silent
// overwrite, and a listing that reads what was saved.
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>

#include "regolith/mapping/SnapshotLibrary.h"

namespace regolith::mapping {
namespace {

namespace fs = std::filesystem;

const CellRange kAll{0, 0, 20, 20, {}};

// A 20 x 20 map with one drive fused into it.
std::shared_ptr<TerrainMap> drivenMap(float p_rock) {
  GridGeometry g;
  g.origin_m = {-5, -5};
  g.resolution_m = 0.5;
  g.rows = g.columns = 20;
  auto map = std::make_shared<TerrainMap>(g, *GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                                          ClassCatalogue::rockAndSand());
  TerrainObservation obs;
  for (int i = 0; i <= 20; ++i) obs.track_m.emplace_back(-3 + 0.3 * i, 0.5, 0);
  obs.probabilities = {p_rock, 1 - p_rock};
  obs.predictive_entropy = 0.2f;
  EXPECT_TRUE(map->fuse(obs).ok());
  return map;
}

class SnapshotLibraryTest : public ::testing::Test {
 protected:
  void SetUp() override {
    dir_ = fs::temp_directory_path() /
           ("regolith_snapshots_" + std::to_string(::getpid()) + "_" +
            ::testing::UnitTest::GetInstance()->current_test_info()->name());
    fs::remove_all(dir_);
  }
  void TearDown() override { fs::remove_all(dir_); }
  fs::path dir_;
};

TEST_F(SnapshotLibraryTest, NamesStayInsideTheFolder) {
  for (const char* good : {"sol-42", "a", "run_1.2", "A-b_C.d"}) {
    EXPECT_TRUE(SnapshotLibrary::validateName(good).ok()) << good;
  }
  for (const char* bad : {"", ".hidden", "..", "../up", "a/b", "a\\b", "sp ace", "tab\t", "x\n"}) {
    EXPECT_EQ(SnapshotLibrary::validateName(bad).code(), absl::StatusCode::kInvalidArgument) << bad;
  }
  EXPECT_EQ(SnapshotLibrary::validateName(std::string(65, 'a')).code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(SnapshotLibrary::validateName(std::string(64, 'a')).ok());
}

TEST_F(SnapshotLibraryTest, SavesLoadsAndListsWithoutSilentOverwrite) {
  SnapshotLibrary library(dir_.string());
  const auto map = drivenMap(0.9f);
  const auto snapshot = map->snapshot();
  auto saved = library.save("sol-1", *snapshot, false);
  ASSERT_TRUE(saved.ok()) << saved.status();
  EXPECT_EQ(saved->map_version, snapshot->version());
  EXPECT_EQ(saved->observed_cells, snapshot->observedCells());
  EXPECT_GT(saved->bytes, 0u);
  EXPECT_TRUE(fs::exists(dir_ / "sol-1.tif"));

  auto loaded = library.load("sol-1");
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  const Layer before = snapshot->layer({LayerKind::kClassProbability, 0}, kAll);
  const Layer after = (*loaded)->layer({LayerKind::kClassProbability, 0}, kAll);
  EXPECT_TRUE(((before.array() - after.array()).abs() < 1e-6f ||
               (before.array().isNaN() && after.array().isNaN()))
                  .all());
  EXPECT_EQ((*loaded)->observedCells(), snapshot->observedCells());

  // The same name again is refused unless asked, and an overwrite is what load() then reads.
  const auto other = drivenMap(0.1f)->snapshot();
  EXPECT_EQ(library.save("sol-1", *other, false).status().code(), absl::StatusCode::kAlreadyExists);
  ASSERT_TRUE(library.save("sol-1", *other, true).ok());
  auto reloaded = library.load("sol-1");
  ASSERT_TRUE(reloaded.ok());
  const Layer rock = (*reloaded)->layer({LayerKind::kClassProbability, 0}, kAll);
  EXPECT_LT(rock.array().isNaN().select(0.f, rock.array()).maxCoeff(), 0.5f)
      << "the overwritten snapshot is the sand drive";

  ASSERT_TRUE(library.save("sol-2", *snapshot, false).ok());
  auto list = library.list();
  ASSERT_TRUE(list.ok()) << list.status();
  ASSERT_EQ(list->size(), 2u);
  std::vector<std::string> names;
  for (const auto& e : *list) names.push_back(e.name);
  std::sort(names.begin(), names.end());
  EXPECT_EQ(names, (std::vector<std::string>{"sol-1", "sol-2"}));

  EXPECT_EQ(library.load("sol-3").status().code(), absl::StatusCode::kNotFound);
  EXPECT_EQ(library.load("../sol-1").status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace regolith::mapping
