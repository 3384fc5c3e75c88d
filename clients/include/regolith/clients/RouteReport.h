#pragma once
// The route report as people and scripts read it: a summary line, stable JSON keys, GeoJSON.

#include <nlohmann/json.hpp>
#include <string>

#include "absl/status/status.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::clients {

// Keys: planner, length_m, cost, grid_optimal_cost, ratio_to_grid_optimum,
// expected_traversal_cost, max_uncertainty, mean_uncertainty, unknown_fraction, class_mass,
// exact, planning_time_s, waypoints ([x_m, y_m]), waypoints_geographic ([lat, lon]).
nlohmann::json routeJson(const v1::PlanPathResponse& route);
// A GeoJSON Feature: the route as a LineString of (longitude, latitude), the report as properties.
// The route as GeoJSON in longitude/latitude on the map's body, the body's CRS declared in a
// `crs` member (a FeatureCollection then; GDAL/QGIS honour it, RFC 7946 readers assume WGS 84).
nlohmann::json routeGeoJson(const v1::PlanPathResponse& route);
// The route as a GeoPackage layer "route" in the body's geographic CRS, with its report's
// figures as fields. FailedPrecondition when the response names no CRS (an older server).
absl::Status writeRouteGeoPackage(const std::string& path, const v1::PlanPathResponse& route);
// GeoJSON's (2008) named-CRS member for a PROJ identifier ("IAU_2015:49900") or WKT.
nlohmann::json geoJsonCrs(const std::string& crs);
std::string routeSummary(const v1::PlanPathResponse& route);

}  // namespace regolith::clients
