#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>

#include "MapFixtures.h"

namespace regolith::mapping {
namespace {


TEST(GeoFrame, RoundTripsBelowAMillimetre) {
  for (const char* body : {"IAU_2015:49900", "IAU_2015:30100", "EPSG:4326"}) {
    auto f = GeoFrame::siteCentred("site", body, -20.0, 30.0);
    ASSERT_TRUE(f.ok()) << body << ": " << f.status();
    for (const Eigen::Vector2d& p :
         {Eigen::Vector2d(0, 0), Eigen::Vector2d(1234.5, -987.25), Eigen::Vector2d(-5e4, 3e4)}) {
      auto g = f->toGeographic(p);
      ASSERT_TRUE(g.ok());
      auto back = f->toMap(*g);
      ASSERT_TRUE(back.ok());
      EXPECT_LT((*back - p).norm(), 1e-3) << body;
    }
    auto origin = f->toGeographic({0, 0});
    EXPECT_NEAR(origin->latitude_deg, -20.0, 1e-9);
    EXPECT_NEAR(origin->longitude_deg, 30.0, 1e-9);
  }
}

TEST(GeoFrame, RejectsUnknownAndGeographicCrs) {
  EXPECT_EQ(GeoFrame::fromCrs("x", "EPSG:999999").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GeoFrame::fromCrs("x", "EPSG:4326").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(GeoFrame::fromCrs("utm", "EPSG:32633").ok());
}

}  // namespace
}  // namespace regolith::mapping
