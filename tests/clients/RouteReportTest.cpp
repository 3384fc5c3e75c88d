#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <ogrsf_frmts.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "regolith/clients/RouteReport.h"

namespace regolith::clients {
namespace {

v1::PlanPathResponse marsRoute() {
  v1::PlanPathResponse r;
  for (const auto& [lat, lon] : {std::pair{18.4447, 77.4508}, std::pair{18.4460, 77.4530}}) {
    auto* g = r.add_waypoints_geographic();
    g->set_latitude_deg(lat);
    g->set_longitude_deg(lon);
  }
  r.set_geographic_crs("IAU_2015:49900");
  r.set_planner("bit*");
  return r;
}

// Opened by GDAL as a GIS would: the route lies on Mars, not on Earth.
TEST(RouteReport, GeoJsonDeclaresTheBodySoGisPlacesTheRouteOnIt) {
  const auto path = std::filesystem::temp_directory_path() /
                    ("regolith_route_" + std::to_string(::getpid()) + ".geojson");
  std::ofstream(path) << routeGeoJson(marsRoute()).dump();
  GDALAllRegister();
  GDALDatasetUniquePtr ds(GDALDataset::Open(path.c_str(), GDAL_OF_VECTOR));
  ASSERT_NE(ds, nullptr);
  OGRLayer* layer = ds->GetLayer(0);
  ASSERT_NE(layer, nullptr);
  const OGRSpatialReference* srs = layer->GetSpatialRef();
  ASSERT_NE(srs, nullptr);
  EXPECT_NE(std::string(srs->GetName()).find("Mars"), std::string::npos) << srs->GetName();
  EXPECT_NEAR(srs->GetSemiMajor(), 3396190, 1);  // the Mars sphere, not WGS 84's 6378137
  OGRFeature* f = layer->GetNextFeature();
  ASSERT_NE(f, nullptr);
  const auto* line = f->GetGeometryRef()->toLineString();
  ASSERT_EQ(line->getNumPoints(), 2);
  EXPECT_NEAR(line->getX(0), 77.4508, 1e-9);  // longitude first, as GeoJSON has it
  EXPECT_NEAR(line->getY(0), 18.4447, 1e-9);
  OGRFeature::DestroyFeature(f);
  ds.reset();
  std::filesystem::remove(path);
}

TEST(RouteReport, GeoPackageHoldsTheRouteOnItsBodyWithItsFigures) {
  const auto path = std::filesystem::temp_directory_path() /
                    ("regolith_route_" + std::to_string(::getpid()) + ".gpkg");
  auto r = marsRoute();
  r.mutable_report()->set_length_m(42.5);
  ASSERT_TRUE(writeRouteGeoPackage(path.string(), r).ok());
  GDALAllRegister();
  GDALDatasetUniquePtr ds(GDALDataset::Open(path.c_str(), GDAL_OF_VECTOR));
  ASSERT_NE(ds, nullptr);
  OGRLayer* layer = ds->GetLayerByName("route");
  ASSERT_NE(layer, nullptr);
  EXPECT_NEAR(layer->GetSpatialRef()->GetSemiMajor(), 3396190, 1);
  OGRFeature* f = layer->GetNextFeature();
  ASSERT_NE(f, nullptr);
  EXPECT_DOUBLE_EQ(f->GetFieldAsDouble("length_m"), 42.5);
  EXPECT_STREQ(f->GetFieldAsString("planner"), "bit*");
  EXPECT_NEAR(f->GetGeometryRef()->toLineString()->getX(1), 77.4530, 1e-9);
  OGRFeature::DestroyFeature(f);
  ds.reset();
  std::filesystem::remove(path);
  r.clear_geographic_crs();
  EXPECT_EQ(writeRouteGeoPackage(path.string(), r).code(), absl::StatusCode::kFailedPrecondition);
}

TEST(RouteReport, GeoJsonWithoutAKnownBodyIsAPlainFeature) {
  auto r = marsRoute();
  r.clear_geographic_crs();
  const auto j = routeGeoJson(r);
  EXPECT_EQ(j["type"], "Feature");
  EXPECT_FALSE(j.contains("crs"));
}

}  // namespace
}  // namespace regolith::clients
