#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "MapFixtures.h"

namespace regolith::mapping {
namespace {


TEST(Grid, RegionBoundsOfAnySizeBecomeTheRightCells) {
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.5;
  g.rows = g.columns = 40;
  // Far beyond int's range once divided by the resolution: clamped, never wrapped round.
  auto all = cellsIn(g, {{-1e12, -1e300}, {1e12, 1e300}});
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->rows, 40);
  EXPECT_EQ(all->columns, 40);
  EXPECT_EQ(cellsIn(g, {{1e12, 1e12}, {2e12, 2e12}}).status().code(),
            absl::StatusCode::kOutOfRange);
  auto half = cellsIn(g, {{0, -1e15}, {1e15, 1e15}});
  ASSERT_TRUE(half.ok());
  EXPECT_EQ(half->column0, 20);
  EXPECT_EQ(half->columns, 20);
}

}  // namespace
}  // namespace regolith::mapping
