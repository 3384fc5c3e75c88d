// Exports that rehearse exactly: a map's prior travels with a full GeoTIFF export and comes back
// through readSnapshotGeoTiff, and a caller's extra bands are cropped to the exported region.
#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "../ScratchDir.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::mapping {
namespace {
namespace fs = std::filesystem;

TerrainMap priorTestMap() {
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.5;
  g.rows = g.columns = 40;
  return TerrainMap(g, *GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                    ClassCatalogue::rockAndSand());
}

const regolith::testing::ScratchDir kScratch("regolith-rehearsal");

std::string scratch(const std::string& name) { return (kScratch / name).string(); }

TEST(RehearsalExport, CarriesThePriorOfNeverObservedCellsBack) {
  auto map = priorTestMap();
  const auto& g = map.geometry();
  // Sand likely over the northern half, rock likely over a patch in the south; rest uniform.
  std::vector<Layer> prior(2, Layer::Constant(g.rows, g.columns, NAN));
  prior[0].bottomRows(20).setConstant(0.1f), prior[1].bottomRows(20).setConstant(0.9f);
  prior[0].block(2, 2, 5, 5).setConstant(0.7f), prior[1].block(2, 2, 5, 5).setConstant(0.3f);
  ASSERT_TRUE(map.setPrior(prior, 2.0f).ok());
  TerrainObservation o;
  o.track_m = {{-5, 1, 0}, {5, 1, 0}};  // through the sand prior
  o.probabilities = {0.8f, 0.2f};
  o.predictive_entropy = 0.3f;
  ASSERT_TRUE(map.fuse(o).ok());
  const auto snapshot = map.snapshot();
  const CellRange all = *cellsIn(g, g.extent());
  ASSERT_TRUE(snapshot->hasPriorEvidence(all));

  const auto tif = scratch("prior.tif");
  ASSERT_TRUE(writeGeoTiff(tif, *snapshot, g.extent(), {}).ok());
  auto raster = readGeoTiff(tif);
  ASSERT_TRUE(raster.ok()) << raster.status();
  EXPECT_EQ(raster->metadata.at("REGOLITH_PRIOR_BANDS"), "1");
  auto back = readSnapshotGeoTiff(tif);
  ASSERT_TRUE(back.ok()) << back.status();
  // Every cell's evidence as the planner reads it, observed or not, comes back.
  const std::vector<LayerRequest> evidence = {
      {LayerKind::kClassProbability, 0}, {LayerKind::kEpistemic}, {LayerKind::kObservationCount}};
  const auto want = snapshot->layers(evidence, all, MapSnapshot::Unobserved::kEvidence);
  const auto got = (*back)->layers(evidence, all, MapSnapshot::Unobserved::kEvidence);
  for (std::size_t b = 0; b < evidence.size(); ++b)
    EXPECT_LT((want[b] - got[b]).cwiseAbs().maxCoeff(), 1e-5f) << "band " << b;
  EXPECT_NEAR(got[0](3, 3), 0.7f, 1e-5);    // the rock patch, never observed
  EXPECT_NEAR(got[0](35, 3), 0.1f, 1e-5);   // the sand half, never observed
  EXPECT_NEAR(got[0](10, 30), 0.5f, 1e-6);  // uniform

  // Without a prior, a full export stays as it was: no prior bands.
  auto plain = priorTestMap();
  ASSERT_TRUE(plain.fuse(o).ok());
  EXPECT_FALSE(plain.snapshot()->hasPriorEvidence(all));
  const auto plain_tif = scratch("plain.tif");
  ASSERT_TRUE(writeGeoTiff(plain_tif, *plain.snapshot(), g.extent(), {}).ok());
  EXPECT_EQ(readGeoTiff(plain_tif)->metadata.count("REGOLITH_PRIOR_BANDS"), 0u);
}

TEST(RehearsalExport, CropsExtraBandsToTheRegionAndRejectsAMismatchedOne) {
  auto map = priorTestMap();
  const auto& g = map.geometry();
  ExportExtras extras;
  Layer ramp(g.rows, g.columns);
  for (int r = 0; r < g.rows; ++r)
    for (int c = 0; c < g.columns; ++c) ramp(r, c) = static_cast<float>(r * 100 + c);
  extras.bands.push_back({"planner_cost_per_m", "1/m", ramp});
  extras.metadata["REGOLITH_PLANNER_RISK_WEIGHT"] = "2";
  const Region region{{-5, -5}, {0, 0}};  // rows and columns 10..19
  const auto tif = scratch("extras.tif");
  ASSERT_TRUE(writeGeoTiff(tif, *map.snapshot(), region, {{LayerKind::kCost}}, {}, extras).ok());
  auto raster = readGeoTiff(tif);
  ASSERT_TRUE(raster.ok()) << raster.status();
  ASSERT_EQ(raster->bands.size(), 2u);
  EXPECT_EQ(raster->bands[1].name, "planner_cost_per_m");
  EXPECT_EQ(raster->bands[1].values.rows(), 10);
  EXPECT_EQ(raster->bands[1].values(0, 0), 10 * 100 + 10);
  EXPECT_EQ(raster->bands[1].values(9, 9), 19 * 100 + 19);
  EXPECT_EQ(raster->metadata.at("REGOLITH_PLANNER_RISK_WEIGHT"), "2");

  extras.bands[0].values = Layer::Zero(3, 3);
  const auto status = writeGeoTiff(tif, *map.snapshot(), region, {}, {}, extras);
  EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(status.message().find("planner_cost_per_m"), std::string::npos);
}

}  // namespace
}  // namespace regolith::mapping
