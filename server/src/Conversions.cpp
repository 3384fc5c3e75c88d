#include "regolith/server/Conversions.h"

namespace regolith::server {

void routeToProto(const planner::Route& route, const mapping::GeoFrame& frame,
                  std::uint64_t map_version, v1::PlanPathResponse* response) {
  for (const auto& w : route.waypoints) {
    auto* p = response->add_waypoints();
    p->set_x_m(w.x());
    p->set_y_m(w.y());
    if (auto geo = frame.toGeographic(w); geo.ok()) {
      auto* g = response->add_waypoints_geographic();
      g->set_latitude_deg(geo->latitude_deg);
      g->set_longitude_deg(geo->longitude_deg);
    }
  }
  auto* r = response->mutable_report();
  r->set_length_m(route.stats.length_m);
  r->set_cost(route.stats.cost);
  r->set_grid_optimal_cost(route.grid_optimal_cost);
  r->set_ratio_to_grid_optimum(route.ratio_to_grid_optimum);
  r->set_expected_traversal_cost(route.stats.expected_traversal_cost);
  r->set_max_uncertainty(route.stats.max_uncertainty);
  r->set_mean_uncertainty(route.stats.mean_uncertainty);
  r->set_unknown_fraction(route.stats.unknown_fraction);
  for (double m : route.stats.class_mass) r->add_class_mass(m);
  r->set_exact(route.exact);
  r->set_planning_time_s(route.planning_time_s);
  response->set_planner(route.planner);
  response->set_map_version(map_version);
}

}  // namespace regolith::server
