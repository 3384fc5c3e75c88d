// Routes for the independent reference (bench/python/route_reference.py): plans random pairs on
// a map with one planner and pricing, and writes what the reference needs — the planner's own
// cost-per-metre raster (GeoTIFF band "planner_cost_per_m", NaN on obstacles) and every route
// with its reported cost, stage and wall time (JSON).
//
// Run: build/bench/bench_routes --map FILE.tif|synthetic:N [--lambda L] [--cvar A]
//        [--planner NAME] [--budget S] [--pairs N] [--seed S] [--no-seed]
//        --raster OUT.tif --json OUT.json
#include <chrono>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <limits>
#include <optional>
#include <nlohmann/json.hpp>
#include <random>
#include <string>

#include "Fields.h"
#include "regolith/mapping/Export.h"
#include "regolith/planner/RoutePlanner.h"

int main(int argc, char** argv) {
  using namespace regolith;
  std::string map = "synthetic:1000", planner_name = "informed-rrt*", raster_path, json_path;
  double lambda = 0, cvar = 0, budget = 2;
  int pairs = 20;
  unsigned seed = 1;
  bool grid_seed = true;
  // --cold: every query builds its cost field anew within its budget, as the server's first
  // query on a map version does (the field build is charged to the budget, as there).
  bool cold = false;
  for (int i = 1; i < argc; ++i) {
    const auto arg = [&](const char* name) { return !std::strcmp(argv[i], name) && i + 1 < argc; };
    if (arg("--map")) map = argv[++i];
    else if (arg("--lambda")) lambda = std::atof(argv[++i]);
    else if (arg("--cvar")) cvar = std::atof(argv[++i]);
    else if (arg("--planner")) planner_name = argv[++i];
    else if (arg("--budget")) budget = std::atof(argv[++i]);
    else if (arg("--pairs")) pairs = std::atoi(argv[++i]);
    else if (arg("--seed")) seed = static_cast<unsigned>(std::atoi(argv[++i]));
    else if (arg("--raster")) raster_path = argv[++i];
    else if (arg("--json")) json_path = argv[++i];
    else if (!std::strcmp(argv[i], "--no-seed")) grid_seed = false;
    else if (!std::strcmp(argv[i], "--cold")) cold = true;
    else {
      std::fprintf(stderr, "unknown or incomplete argument %s\n", argv[i]);
      return 2;
    }
  }
  const auto fail = [](const absl::Status& s) {
    std::fprintf(stderr, "%s\n", s.ToString().c_str());
    return 1;
  };
  std::shared_ptr<const mapping::MapSnapshot> snapshot;
  if (map.rfind("synthetic:", 0) == 0) {
    snapshot = bench::obstacleField(std::atoi(map.c_str() + 10));
  } else {
    auto read = mapping::readSnapshotGeoTiff(map);
    if (!read.ok()) return fail(read.status());
    snapshot = *read;
  }
  planner::CostOptions options;
  options.risk_weight = lambda;
  options.cvar_alpha = cvar;
  const auto built = std::chrono::steady_clock::now();
  auto field = planner::CostField::build(snapshot, options);
  if (!field.ok()) return fail(field.status());
  const double build_s =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - built).count();
  std::printf("cost field %d x %d built in %.2f s\n", field->geometry().rows,
              field->geometry().columns, build_s);
  auto kind = planner::plannerFromName(planner_name);
  if (!kind.ok()) return fail(kind.status());

  const auto& g = field->geometry();
  if (!raster_path.empty()) {
    mapping::RasterSet raster;
    raster.geometry = g;
    raster.crs_wkt = snapshot->frame().wkt();
    mapping::Layer band = field->costPerMetre();
    for (Eigen::Index k = 0; k < band.size(); ++k)
      if (!std::isfinite(band.data()[k])) band.data()[k] = std::numeric_limits<float>::quiet_NaN();
    raster.bands.push_back({"planner_cost_per_m", "1/m", std::move(band)});
    raster.metadata = {{"REGOLITH_RISK_WEIGHT", std::to_string(lambda)},
                       {"REGOLITH_CVAR_ALPHA", std::to_string(cvar)}};
    if (auto s = mapping::writeGeoTiff(raster_path, raster); !s.ok()) return fail(s);
  }

  std::mt19937 rng(seed);
  std::uniform_real_distribution<double> ux(g.origin_m.x(), g.max_m().x()),
      uy(g.origin_m.y(), g.max_m().y());
  const auto draw = [&] {
    for (;;) {
      const planner::Position p(ux(rng), uy(rng));
      if (field->traversable(p)) return p;
    }
  };
  nlohmann::json routes = nlohmann::json::array();
  double worst_time = 0;
  for (int k = 0; k < pairs;) {
    planner::PlanRequest req;
    req.start = draw(), req.goal = draw();
    if ((req.goal - req.start).norm() < 10 * g.resolution_m) continue;
    req.planner = *kind;
    req.time_budget_s = budget;
    req.grid_seed = grid_seed;
    const auto t0 = std::chrono::steady_clock::now();
    std::optional<planner::CostField> fresh;
    if (cold) {
      auto rebuilt = planner::CostField::build(snapshot, options);
      if (!rebuilt.ok()) return fail(rebuilt.status());
      fresh = std::move(*rebuilt);
      const double spent = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
      req.time_budget_s = std::max(budget - spent, 0.05 * budget);  // as the server does
    }
    auto route = planner::planRoute(fresh ? *fresh : *field, req);
    const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
    if (!route.ok() && route.status().code() == absl::StatusCode::kNotFound) continue;  // unreachable
    ++k;
    nlohmann::json r = {{"start", {req.start.x(), req.start.y()}},
                        {"goal", {req.goal.x(), req.goal.y()}},
                        {"wall_s", wall}};
    if (route.ok()) {
      nlohmann::json w = nlohmann::json::array();
      for (const auto& p : route->waypoints) w.push_back({p.x(), p.y()});
      r["waypoints"] = w;
      r["cost"] = route->stats.cost;
      r["grid_cost"] = route->grid_optimal_cost;
      r["stage"] = route->stage;
    } else {
      r["error"] = route.status().ToString();
    }
    worst_time = std::max(worst_time, wall);
    std::printf("%2d  %-8s cost %10.3f  grid %10.3f  %.2f s\n", k,
                route.ok() ? route->stage.c_str() : "error", route.ok() ? route->stats.cost : 0.0,
                route.ok() ? route->grid_optimal_cost : 0.0, wall);
    std::fflush(stdout);
    routes.push_back(r);
  }
  const nlohmann::json out = {{"map", map},         {"planner", planner_name},
                              {"risk_weight", lambda}, {"cvar_alpha", cvar},
                              {"budget_s", budget},  {"grid_seed", grid_seed},
                              {"worst_wall_s", worst_time}, {"field_build_s", build_s},
                              {"routes", routes}};
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(1) << "\n";
  return 0;
}
