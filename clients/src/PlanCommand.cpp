// `regolith plan`: one route or a sweep over risk weights, from the server or offline on a
// GeoTIFF export (--map), in map metres or latitude / longitude (--geographic).
#include <iostream>

#include "CliOutput.h"
#include "MapCommands.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/api/Conversions.h"
#include "regolith/clients/RouteReport.h"
#include "regolith/mapping/Export.h"
#include "regolith/planner/RoutePlanner.h"

namespace regolith::clients {
namespace {

// Plans on a saved GeoTIFF export with no server, answering in the server's shape. Unless the
// pricing was given on the command line, a rehearsal export's own (its REGOLITH_PLANNER_*
// metadata) applies, so the route costs what it cost on the server.
absl::StatusOr<v1::PlanPathResponse> planOffline(const std::string& map_file,
                                                 const v1::PlanPathRequest& req,
                                                 const std::string& planner_name,
                                                 bool pricing_given) {
  auto snapshot = mapping::readSnapshotGeoTiff(map_file);
  if (!snapshot.ok()) return snapshot.status();
  auto cost = api::costOptionsOf(req);
  if (!cost.ok()) return cost.status();
  if (!pricing_given) {
    auto metadata = mapping::readGeoTiffMetadata(map_file);
    if (!metadata.ok()) return metadata.status();
    auto exported = api::pricingOfExport(*metadata);
    if (!exported.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(map_file, ": ", exported.status().message()));
    }
    if (*exported) {
      *cost = **exported;
      std::cerr << absl::StrFormat(
          "pricing from the export: risk weight %g, CVaR %g, unknown cells %s, novel cells %s\n",
          cost->risk_weight, cost->cvar_alpha, planner::policyName(cost->unknown_cells),
          planner::policyName(cost->novel_cells));
    }
  }
  auto field = planner::CostField::build(*snapshot, *cost);
  if (!field.ok()) return field.status();
  planner::PlanRequest plan;
  plan.start = {req.start().x_m(), req.start().y_m()};
  plan.goal = {req.goal().x_m(), req.goal().y_m()};
  auto kind = planner::plannerFromName(planner_name);
  if (!kind.ok()) return kind.status();
  plan.planner = *kind;
  plan.time_budget_s = req.time_budget_s();
  auto route = planner::planRoute(*field, plan);
  if (!route.ok()) return route.status();
  v1::PlanPathResponse out;
  api::routeToProto(*route, (*snapshot)->frame(), (*snapshot)->version(), &out);
  return out;
}

absl::StatusOr<v1::Planner> protoPlanner(const std::string& name) {
  auto kind = planner::plannerFromName(name);
  if (!kind.ok()) return kind.status();
  return api::protoPlanner(*kind);
}

// Longitude, latitude [deg] -> site metres, in the frame of the export (`map_file`) or of the
// server's map.
absl::Status toMapFrame(const std::string& map_file, RegolithClient& client,
                        std::initializer_list<std::vector<double>*> points) {
  std::string wkt;
  if (!map_file.empty()) {
    auto raster = regolith::mapping::readGeoTiff(map_file);
    if (!raster.ok()) return raster.status();
    wkt = raster->crs_wkt;
  } else {
    auto i = client.info();
    if (!i.ok()) return i.status();
    wkt = i->map().crs_wkt();
  }
  auto frame = regolith::mapping::GeoFrame::fromCrs("map", wkt);
  if (!frame.ok()) return frame.status();
  for (auto* p : points) {
    auto xy = frame->toMap({(*p)[0], (*p)[1]});
    if (!xy.ok()) return xy.status();
    *p = {xy->x(), xy->y()};
  }
  return absl::OkStatus();
}

// The risk sweep as a table on stdout; the routes as JSON (with their risk weight).
nlohmann::json sweepTable(const v1::PlanRoutesResponse& routes,
                          const std::vector<double>& weights) {
  std::cout << absl::StrFormat("%8s %9s %9s %8s %8s %8s %9s %6s\n", "lambda", "length m", "cost",
                               "ratio", "max U", "mean U", "unknown", "exact");
  nlohmann::json all = nlohmann::json::array();
  for (int i = 0; i < routes.routes_size(); ++i) {
    const auto& rr = routes.routes(i).report();
    std::cout << absl::StrFormat("%8.2f %9.1f %9.1f %8.3f %8.2f %8.2f %8.0f%% %6s\n", weights[i],
                                 rr.length_m(), rr.cost(), rr.ratio_to_grid_optimum(),
                                 rr.max_uncertainty(), rr.mean_uncertainty(),
                                 100 * rr.unknown_fraction(), rr.exact() ? "yes" : "no");
    auto j = routeJson(routes.routes(i));
    j["risk_weight"] = weights[i];
    all.push_back(j);
  }
  return all;
}

}  // namespace

void MapCommands::addPlan(CLI::App& app) {
  plan_ = app.add_subcommand("plan", "plan a route over the server's map");
  plan_->add_option("--from", from_, "start x,y [m] (lat,lon [deg] with --geographic)")
      ->expected(2)
      ->delimiter(',')
      ->required();
  plan_->add_option("--to", to_, "goal x,y [m] (lat,lon [deg] with --geographic)")
      ->expected(2)
      ->delimiter(',')
      ->required();
  plan_->add_flag("--geographic", geographic_,
                  "--from and --to are latitude,longitude on the map's body");
  plan_->add_option("--risk-weight", risk_, "lambda: cost per metre of full uncertainty")
      ->capture_default_str();
  plan_
      ->add_option(
          "--planner", planner_name_,
          "one of: rrt*, informed-rrt*, bit*, prm*, rrt-connect, abit*, ait*, lazy-prm*, fmt*")
      ->capture_default_str();
  plan_->add_option("--time", seconds_, "planning time budget [s]")->capture_default_str();
  plan_->add_option("--json", json_path_, "write the route report as JSON");
  plan_
      ->add_option("--cvar", cvar_alpha_,
                   "price cells by CVaR at this level (0, 1] instead of the mean")
      ->capture_default_str();
  plan_->add_option("--map", map_file_,
                    "plan offline on a GeoTIFF map export instead of asking a server");
  plan_->add_option("--geojson", geojson_path_,
                    "write the route as GeoJSON (longitude, latitude, the body's CRS declared)");
  plan_->add_option("--gpkg", gpkg_path_, "write the route as a GeoPackage layer 'route'");
  plan_
      ->add_option("--risk-weights", risk_sweep_,
                   "compare routes for several lambdas, e.g. 0,1,5 (server only; same map version)")
      ->delimiter(',');
  plan_->add_option("--snapshot", snapshot_name_,
                    "plan on a saved snapshot instead of the live map");
  plan_->add_option("--unknown", unknown_policy_, "never-observed cells: prior or forbidden")
      ->capture_default_str();
  plan_
      ->add_option("--novel", novel_policy_,
                   "cells of novel terrain (novelty layer >= 0.5): unknown (priced as never "
                   "observed) or trust (priced from their evidence)")
      ->check(CLI::IsMember({"unknown", "trust"}))
      ->capture_default_str();
  map_export_->add_flag("--route-cost", route_cost_,
                        "GeoTIFF / COG: add the planner's cost per metre (band planner_cost_per_m) "
                        "priced by --risk-weight, --cvar, --unknown and --novel, for rehearsal");
  map_export_->add_option("--risk-weight", risk_, "with --route-cost: lambda");
  map_export_->add_option("--cvar", cvar_alpha_, "with --route-cost: CVaR level (0, 1]; 0: mean");
  map_export_->add_option("--unknown", unknown_policy_, "with --route-cost: prior or forbidden")
      ->check(CLI::IsMember({"prior", "forbidden"}));
  map_export_->add_option("--novel", novel_policy_, "with --route-cost: unknown or trust")
      ->check(CLI::IsMember({"unknown", "trust"}));
}

int MapCommands::runPlan(RegolithClient& client) {
  if (*plan_) {
    if (geographic_) {
      if (auto st = toMapFrame(map_file_, client, {&from_, &to_}); !st.ok())
        return report(st, "plan");
    }
    v1::PlanPathRequest req;
    req.mutable_start()->set_x_m(from_[0]);
    req.mutable_start()->set_y_m(from_[1]);
    req.mutable_goal()->set_x_m(to_[0]);
    req.mutable_goal()->set_y_m(to_[1]);
    req.set_risk_weight(risk_);
    req.set_cvar_alpha(cvar_alpha_);
    req.set_snapshot(snapshot_name_);
    req.set_time_budget_s(seconds_);
    auto p = protoPlanner(planner_name_);
    if (!p.ok()) return report(p.status(), "plan");
    req.set_planner(*p);
    const auto unknown = regolith::planner::unknownCellPolicyFromName(unknown_policy_);
    const auto novel = regolith::planner::novelCellPolicyFromName(novel_policy_);
    if (!unknown || !novel) {
      return report(absl::InvalidArgumentError(
                        "--unknown must be prior or forbidden, --novel unknown or trust"),
                    "plan");
    }
    req.set_unknown_cells(regolith::api::protoUnknownCells(*unknown));
    req.set_novel_cells(regolith::api::protoNovelCells(*novel));
    if (!risk_sweep_.empty()) {
      if (!map_file_.empty()) {
        return report(absl::InvalidArgumentError("--risk-weights asks the server; drop --map"),
                      "plan");
      }
      v1::PlanRoutesRequest sweep;
      *sweep.mutable_base() = req;
      for (double w : risk_sweep_) sweep.add_risk_weights(w);
      auto routes =
          client.planRoutes(sweep, seconds_ * static_cast<double>(risk_sweep_.size()) + 30);
      if (!routes.ok()) return report(routes.status(), "plan");
      writeJson(json_path_, sweepTable(*routes, risk_sweep_));
      return 0;
    }
    absl::StatusOr<v1::PlanPathResponse> r;
    if (!map_file_.empty()) {
      const bool pricing_given = plan_->count("--risk-weight") + plan_->count("--cvar") +
                                     plan_->count("--unknown") + plan_->count("--novel") >
                                 0;
      r = planOffline(map_file_, req, planner_name_, pricing_given);
    } else {
      r = client.plan(req, seconds_ + 30);
    }
    if (!r.ok()) return report(r.status(), "plan");
    std::cout << routeSummary(*r) << "\n";
    writeJson(json_path_, routeJson(*r));
    if (!geojson_path_.empty()) writeJson(geojson_path_, routeGeoJson(*r));
    if (!gpkg_path_.empty()) {
      if (auto s = writeRouteGeoPackage(gpkg_path_, *r); !s.ok()) return report(s, "plan");
    }
    return 0;
  }
  return -1;
}

}  // namespace regolith::clients
