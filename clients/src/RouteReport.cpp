#include "regolith/clients/RouteReport.h"

#include "absl/strings/str_format.h"
#include "regolith/mapping/VectorExport.h"

namespace regolith::clients {

nlohmann::json routeJson(const v1::PlanPathResponse& r) {
  nlohmann::json waypoints = nlohmann::json::array(), geographic = nlohmann::json::array();
  for (const auto& w : r.waypoints()) waypoints.push_back({w.x_m(), w.y_m()});
  for (const auto& g : r.waypoints_geographic())
    geographic.push_back({g.latitude_deg(), g.longitude_deg()});
  const auto& rep = r.report();
  return {{"planner", r.planner()},
          {"length_m", rep.length_m()},
          {"cost", rep.cost()},
          {"grid_optimal_cost", rep.grid_optimal_cost()},
          {"ratio_to_grid_optimum", rep.ratio_to_grid_optimum()},
          {"expected_traversal_cost", rep.expected_traversal_cost()},
          {"max_uncertainty", rep.max_uncertainty()},
          {"mean_uncertainty", rep.mean_uncertainty()},
          {"unknown_fraction", rep.unknown_fraction()},
          {"class_mass", std::vector<double>(rep.class_mass().begin(), rep.class_mass().end())},
          {"exact", rep.exact()},
          {"planning_time_s", rep.planning_time_s()},
          {"map_version", r.map_version()},
          {"waypoints", waypoints},
          {"waypoints_geographic", geographic}};
}

absl::Status writeRouteGeoPackage(const std::string& path, const v1::PlanPathResponse& r) {
  if (r.geographic_crs().empty()) {
    return absl::FailedPreconditionError(
        "the server's answer names no geographic CRS for the route (an older server?)");
  }
  mapping::GeoLine line;
  for (const auto& g : r.waypoints_geographic())
    line.points.push_back({g.latitude_deg(), g.longitude_deg()});
  const auto& rep = r.report();
  line.numbers = {{"length_m", rep.length_m()},
                  {"cost", rep.cost()},
                  {"grid_optimal_cost", rep.grid_optimal_cost()},
                  {"ratio_to_grid_optimum", rep.ratio_to_grid_optimum()},
                  {"max_uncertainty", rep.max_uncertainty()},
                  {"mean_uncertainty", rep.mean_uncertainty()},
                  {"unknown_fraction", rep.unknown_fraction()},
                  {"map_version", static_cast<double>(r.map_version())}};
  line.strings = {{"planner", r.planner()}};
  return mapping::writeGeoPackageLines(path, "route", r.geographic_crs(), {line});
}

nlohmann::json geoJsonCrs(const std::string& crs) {
  return {{"type", "name"}, {"properties", {{"name", crs}}}};
}

nlohmann::json routeGeoJson(const v1::PlanPathResponse& r) {
  nlohmann::json line = nlohmann::json::array();
  for (const auto& g : r.waypoints_geographic())
    line.push_back({g.longitude_deg(), g.latitude_deg()});
  auto properties = routeJson(r);
  properties.erase("waypoints_geographic");
  nlohmann::json feature = {{"type", "Feature"},
                            {"geometry", {{"type", "LineString"}, {"coordinates", line}}},
                            {"properties", properties}};
  if (r.geographic_crs().empty()) return feature;
  // The body, declared: without it GIS tools read longitude/latitude as Earth's (WGS 84).
  return {{"type", "FeatureCollection"},
          {"crs", geoJsonCrs(r.geographic_crs())},
          {"features", nlohmann::json::array({feature})}};
}

std::string routeSummary(const v1::PlanPathResponse& r) {
  const auto& rep = r.report();
  return absl::StrFormat(
      "%s route (%s): length %.1f m, cost %.2f, grid optimum %.2f (ratio %.3f), expected traversal "
      "cost %.2f,\n"
      "  uncertainty max %.2f mean %.2f, unknown %.0f%%, planned in %.2f s, %d waypoints",
      r.planner(), rep.exact() ? "exact" : "approximate", rep.length_m(), rep.cost(),
      rep.grid_optimal_cost(), rep.ratio_to_grid_optimum(), rep.expected_traversal_cost(),
      rep.max_uncertainty(), rep.mean_uncertainty(), 100 * rep.unknown_fraction(),
      rep.planning_time_s(), r.waypoints_size());
}

}  // namespace regolith::clients
