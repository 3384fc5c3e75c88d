#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "MapFixtures.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {
namespace {

using fixtures::smallMap;

// Orbital imagery says the east half is sand: the prior shows where the rover never drove, and
// the rover's evidence overturns it where it did.
TEST(PriorMap, ImportsProbabilityOrCostBandsAndEvidenceRefinesThem) {
  auto map = smallMap();  // 40 x 40 cells of 0.5 m from (-10, -10), rock 0.3 / sand 2.0
  RasterSet prior;
  prior.geometry = map.geometry();
  prior.crs_wkt = map.frame().wkt();
  NamedBand cost{"cost", "", Layer::Constant(40, 40, 0.3f)};
  cost.values.rightCols(20).setConstant(2.0f);  // east: sand
  cost.values(0, 0) = std::numeric_limits<float>::quiet_NaN();
  prior.bands.push_back(cost);
  const auto path = (std::filesystem::temp_directory_path() / "regolith_prior.tif").string();
  ASSERT_TRUE(writeGeoTiff(path, prior).ok());
  auto cells = importPriorGeoTiff(map, path, 4.0f);
  ASSERT_TRUE(cells.ok()) << cells.status();
  EXPECT_EQ(*cells, 40u * 40u - 1);
  auto s = map.snapshot();
  const Index east = *s->geometry().indexOf({7, 3}), west = *s->geometry().indexOf({-7, 3});
  EXPECT_FALSE(s->observed(east));
  EXPECT_GT(s->probability(east, 1), 0.99f);
  EXPECT_GT(s->probability(west, 0), 0.99f);
  EXPECT_NEAR(s->expectedCost(east), 2.0f, 0.01f);
  EXPECT_NEAR(s->probability({0, 0}, 0), 0.5f, 1e-6) << "NaN keeps the uniform prior";

  // Confident rock evidence on the east side overturns the sand prior.
  TerrainObservation obs;
  obs.track_m = {{6, 3, 0}, {8, 3, 0}};
  obs.probabilities = {0.99f, 0.01f};
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(map.fuse(obs).ok());
  EXPECT_GT(map.snapshot()->probability(east, 0), 0.5f);
  EXPECT_EQ(importPriorGeoTiff(map, path, 1.0f).status().code(),
            absl::StatusCode::kFailedPrecondition)
      << "a prior comes before the evidence";

  // Another CRS, or no usable band, is refused.
  auto fresh = smallMap();
  prior.crs_wkt = GeoFrame::fromCrs("utm", "EPSG:32633")->wkt();
  ASSERT_TRUE(writeGeoTiff(path, prior).ok());
  EXPECT_EQ(importPriorGeoTiff(fresh, path, 1.0f).status().code(),
            absl::StatusCode::kFailedPrecondition);
  prior.crs_wkt = fresh.frame().wkt();
  prior.bands[0].name = "brightness";
  ASSERT_TRUE(writeGeoTiff(path, prior).ok());
  EXPECT_EQ(importPriorGeoTiff(fresh, path, 1.0f).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace regolith::mapping
