#include <gtest/gtest.h>

#include <cmath>

#include "regolith/clients/MapSelection.h"

namespace regolith::clients {
namespace {

TEST(MapSelection, RegionIsFourOrderedValuesOrTheWholeMap) {
  auto whole = regionFromValues({});
  ASSERT_TRUE(whole.ok());
  EXPECT_EQ(whole->max_x_m(), 0);
  auto r = regionFromValues({-10, -5, 20, 15.5});
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_EQ(r->min_x_m(), -10);
  EXPECT_EQ(r->min_y_m(), -5);
  EXPECT_EQ(r->max_x_m(), 20);
  EXPECT_EQ(r->max_y_m(), 15.5);
  for (const auto& bad : std::vector<std::vector<double>>{
           {1, 2, 3}, {0, 0, 0, 1}, {5, 0, 1, 1}, {0, 0, std::nan(""), 1}}) {
    const auto status = regionFromValues(bad).status();
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << bad.size();
    EXPECT_NE(status.message().find("--region"), std::string::npos) << status;
  }
}

TEST(MapSelection, LayerNamesAreTheBandNames) {
  auto layers = layersFromNames({"cost", "entropy", "probability", "risk_cost"});
  ASSERT_TRUE(layers.ok()) << layers.status();
  EXPECT_EQ(*layers,
            (std::vector<v1::MapLayer>{v1::MAP_LAYER_COST, v1::MAP_LAYER_ENTROPY,
                                       v1::MAP_LAYER_CLASS_PROBABILITY, v1::MAP_LAYER_RISK_COST}));
  const auto bad = layersFromNames({"cost", "slope"}).status();
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("'slope'"), std::string::npos) << bad;
  EXPECT_NE(bad.message().find("observation_count"), std::string::npos) << bad;
}

}  // namespace
}  // namespace regolith::clients
