#include "regolith/clients/Demo.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/RouteReport.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/mapping/Export.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/telemetry/LabelledCsv.h"

namespace regolith::clients {
namespace fs = std::filesystem;
namespace {

// A cautious planner's risk weight: a fully uncertain cell costs 5 more per metre.
constexpr double kCautiousLambda = 5.0;

int failed(const std::string& step, const absl::Status& s) {
  std::cerr << "demo: " << step << " failed: " << s << "\n";
  return 1;
}

// Majority ground-truth label of the log samples inside [t0, t1].
int labelOver(const telemetry::Recording& log, std::int64_t t0, std::int64_t t1) {
  const auto begin =
      std::lower_bound(log.time_ns.begin(), log.time_ns.end(), t0) - log.time_ns.begin();
  const auto end =
      std::upper_bound(log.time_ns.begin(), log.time_ns.end(), t1) - log.time_ns.begin();
  std::map<int, int> counts;
  for (auto i = begin; i < end; ++i) ++counts[log.labels[i]];
  int best = -1, n = -1;
  for (const auto& [label, c] : counts) {
    if (c > n) best = label, n = c;
  }
  return best;
}

}  // namespace

classifier::TrainingJob defaultModelCommand(const std::string& data, const std::string& out_dir,
                                            int epochs, std::uint64_t seed) {
  classifier::TrainingJob cmd;
  cmd.data = data;
  cmd.out_dir = out_dir;
  cmd.model.filters = {16, 32};
  cmd.model.kernels = {8, 5};
  cmd.model.pool = 4;
  cmd.training.epochs = epochs;
  cmd.training.patience = 4;
  cmd.training.seed = seed;
  return cmd;
}

int runDemo(const DemoOptions& o) {
  const auto t_start = std::chrono::steady_clock::now();
  const fs::path out(o.out_dir);
  fs::create_directories(out);
  std::cout << "Regolith demo -> " << fs::absolute(out).string() << "\n";

  // 1. A simulated site: training traverses and one separate mission traverse.
  std::cout << "[1/6] simulating site and logs\n";
  SimulateOptions sim_train;
  sim_train.out_dir = (out / "train").string();
  sim_train.traverses = o.training_traverses;
  sim_train.site.seed = o.seed;
  sim_train.rover.seed = o.seed;
  auto train_data = simulate(sim_train, std::cout);
  if (!train_data.ok()) return failed("simulate", train_data.status());
  SimulateOptions sim_mission = sim_train;
  sim_mission.out_dir = (out / "mission").string();
  sim_mission.traverses = 1;
  sim_mission.waypoints_per_traverse = 5;
  sim_mission.prefix = "mission";
  sim_mission.rover.seed = o.seed + 1000;
  auto mission_data = simulate(sim_mission, std::cout);
  if (!mission_data.ok()) return failed("simulate mission", mission_data.status());

  // 2. A small 1-D CNN with MC dropout, unless a bundle is given.
  std::string model_dir = o.model_dir;
  nlohmann::json training = nullptr;
  if (model_dir.empty()) {
    std::cout
        << "[2/6] training a 1-D CNN + MC dropout (fused IMU + wheels, window 400, step 100)\n";
    model_dir = (out / "model").string();
    auto trained =
        classifier::trainBundle(defaultModelCommand((out / "train" / "logs").string(), model_dir, o.epochs, o.seed),
              std::cout);
    if (!trained.ok()) return failed("train", trained.status());
    classifier::printMetrics(std::cout, trained->test, trained->class_names);
    training = classifier::metricsJson(trained->test, trained->class_names);
  } else {
    std::cout << "[2/6] using model " << model_dir << "\n";
  }

  // 3. The real server on a free loopback port.
  std::cout << "[3/6] starting regolith-server on loopback\n";
  const auto& site = sim_train.site;
  auto server = ServerProcess::start(
      findServerBinary(),
      {"--model", model_dir, "--map-origin",
       absl::StrCat(-site.width_m / 2, ",", -site.height_m / 2), "--map-size",
       absl::StrCat(site.width_m, ",", site.height_m), "--resolution",
       absl::StrCat(site.resolution_m), "--frame-body", site.body_crs, "--frame-lat",
       absl::StrCat(site.latitude0_deg), "--frame-lon", absl::StrCat(site.longitude0_deg)},
      (out / "server").string());
  if (!server.ok()) return failed("start server", server.status());
  RegolithClient client((*server)->address());
  if (auto s = client.waitReady(30); !s.ok()) return failed("connect", s);
  std::cout << "  listening on " << (*server)->address() << "\n";

  // 4. Stream the mission log and score the estimates against ground truth.
  std::cout << "[4/6] streaming the mission log\n";
  auto mission = telemetry::readLabelledCsv(mission_data->logs.front(), mission_data->class_names);
  if (!mission.ok()) return failed("read mission", mission.status());
  auto chunks = api::chunksFromRecording(*mission, "demo-rover", 4, 50);
  if (!chunks.ok()) return failed("chunk mission", chunks.status());
  int right = 0, scored = 0, idle = 0;
  double mean_entropy = 0;
  auto estimates = client.stream(*chunks, {}, [&](const v1::TerrainEstimate& e) {
    if (e.idle()) {  // standing still: not classified
      ++idle;
      return;
    }
    const int truth = labelOver(*mission, e.span().start_ns(), e.span().end_ns());
    right += static_cast<int>(e.predicted_class()) == truth;
    mean_entropy += e.predictive_entropy_nats();
    ++scored;
    if (scored % 50 == 0) std::cout << "  " << scored << " estimates\n" << std::flush;
  });
  if (!estimates.ok()) return failed("stream", estimates.status());
  const double window_accuracy = scored ? static_cast<double>(right) / scored : 0;
  if (scored) mean_entropy /= scored;
  std::cout << absl::StrFormat(
      "  %d estimates (%d idle, standing still), window accuracy %.3f, mean entropy %.3f nats\n",
      estimates->size(), idle, window_accuracy, mean_entropy);

  // 5. The map: accuracy on observed cells against the site's ground truth, and exports.
  std::cout << "[5/6] fetching and exporting the map\n";
  v1::GetMapRequest map_request;
  map_request.add_layers(v1::MAP_LAYER_ARGMAX_CLASS);
  map_request.add_layers(v1::MAP_LAYER_OBSERVATION_COUNT);
  map_request.add_layers(v1::MAP_LAYER_CLASS_PROBABILITY);  // one layer per class, from index 2
  auto map = client.getMap(map_request);
  if (!map.ok()) return failed("get map", map.status());
  auto truth = mapping::readGeoTiff(train_data->ground_truth);
  if (!truth.ok()) return failed("read ground truth", truth.status());
  const auto& g = map->geometry();
  const auto& argmax = map->layers(0).values();
  const auto& count = map->layers(1).values();
  int observed = 0, correct_cells = 0;
  std::vector<float> cell_confidence;  // the map's probability of its most probable class
  std::vector<bool> cell_correct;
  for (std::uint32_t r = 0; r < g.rows(); ++r) {
    for (std::uint32_t c = 0; c < g.columns(); ++c) {
      const std::size_t i = static_cast<std::size_t>(r) * g.columns() + c;
      if (count[static_cast<int>(i)] <= 0) continue;
      ++observed;
      // GetMap rows are north-up; the raster is south-first.
      const float true_class =
          truth->bands[0].values(static_cast<int>(g.rows() - 1 - r), static_cast<int>(c));
      const bool right = std::lround(argmax[static_cast<int>(i)]) == std::lround(true_class);
      correct_cells += right;
      const auto k = static_cast<int>(std::lround(argmax[static_cast<int>(i)]));
      cell_confidence.push_back(map->layers(2 + k).values(static_cast<int>(i)));
      cell_correct.push_back(right);
    }
  }
  const double map_accuracy = observed ? static_cast<double>(correct_cells) / observed : 0;
  std::cout << absl::StrFormat("  %d observed cells, map accuracy %.3f\n", observed, map_accuracy);
  // Calibration of the map: do cells that say p = 0.8 hold the right class ~80 % of the time?
  const double map_ece = classifier::topLabelEce(cell_confidence, cell_correct, 10);
  nlohmann::json reliability = nlohmann::json::array();
  for (int b = 0; b < 10; ++b) {
    double conf = 0;
    int n = 0, hits = 0;
    for (std::size_t i = 0; i < cell_confidence.size(); ++i) {
      if (std::min(9, static_cast<int>(cell_confidence[i] * 10)) != b) continue;
      conf += cell_confidence[i], hits += cell_correct[i], ++n;
    }
    if (n == 0) continue;
    reliability.push_back({{"confidence_from", b / 10.0},
                           {"cells", n},
                           {"mean_confidence", conf / n},
                           {"accuracy", static_cast<double>(hits) / n}});
    std::cout << absl::StrFormat("    cells with p in [%.1f, %.1f): %4d, mean p %.2f, right %.2f\n",
                                 b / 10.0, (b + 1) / 10.0, n, conf / n,
                                 static_cast<double>(hits) / n);
  }
  std::cout << absl::StrFormat("  map calibration: top-label ECE %.3f (10 bins)\n", map_ece);
  nlohmann::json exports = nlohmann::json::object();
  for (const auto& [format, name] : {std::pair{v1::EXPORT_FORMAT_GEOTIFF, "map.tif"},
                                     std::pair{v1::EXPORT_FORMAT_COG, "map-cog.tif"},
                                     std::pair{v1::EXPORT_FORMAT_PNG, "map.png"},
                                     std::pair{v1::EXPORT_FORMAT_PNG_COST, "map-cost.png"},
                                     std::pair{v1::EXPORT_FORMAT_PNG_ENTROPY, "map-entropy.png"},
                                     std::pair{v1::EXPORT_FORMAT_OCTOMAP, "map.ot"},
                                     std::pair{v1::EXPORT_FORMAT_OCTOMAP_COST, "map-cost.ot"},
                                     std::pair{v1::EXPORT_FORMAT_TERRAIN_OCTREE, "terrain.ot"}}) {
    v1::ExportMapRequest req;
    req.set_format(format);
    auto bytes = client.exportMap(req, (out / name).string());
    if (!bytes.ok()) return failed(absl::StrCat("export ", name), bytes.status());
    exports[name] = *bytes;
    std::cout << absl::StrFormat("  %s: %d bytes\n", (out / name).string(), *bytes);
  }

  // 6. Routes between two points of the driven track where going back along the (known)
  // track is about twice as long as the straight line across never-observed ground: a plain
  // route (lambda 0) takes the short cut, one cautious about uncertainty (lambda 5) the track.
  std::cout << "[6/6] planning routes\n";
  const auto& first = mission->values;
  auto xi = mission->columnIndex("x_m"), yi = mission->columnIndex("y_m");
  if (!xi.ok() || !yi.ok()) return failed("mission pose", xi.ok() ? yi.status() : xi.status());
  const auto at = [&](Eigen::Index i) { return Eigen::Vector2d(first(*xi, i), first(*yi, i)); };
  // Pick the pair of track points whose grid-optimal routes on the exported map differ most
  // between lambda 0 and lambda 5: where the bold route would cost a cautious planner most
  // more than its own. That is where caution changes the answer.
  auto saved = mapping::readSnapshotGeoTiff((out / "map.tif").string());
  if (!saved.ok()) return failed("read the exported map", saved.status());
  auto bold_field = planner::CostField::build(*saved, {0.0});
  auto cautious_field = planner::CostField::build(*saved, {kCautiousLambda});
  if (!bold_field.ok() || !cautious_field.ok()) return failed("cost fields", bold_field.status());
  Eigen::Index a = mission->sampleCount() / 5, b = mission->sampleCount() * 4 / 5;
  double best_gap = -1;
  const Eigen::Index stride =
      std::max<Eigen::Index>(100, mission->sampleCount() / 30);  // ~30 points
  for (Eigen::Index i = 0; i < mission->sampleCount(); i += stride) {
    for (Eigen::Index j = i + stride; j < mission->sampleCount(); j += stride) {
      if ((at(j) - at(i)).norm() < 15) continue;
      auto bold = planner::gridOptimalRoute(*bold_field, at(i), at(j));
      auto cautious = planner::gridOptimalRoute(*cautious_field, at(i), at(j));
      if (!bold.ok() || !cautious.ok()) continue;
      // How much a cautious planner saves by not taking the bold route: a large saving makes
      // the difference plain to see (and easy for a sampling planner to find).
      const double cautious_cost = cautious_field->routeCost(*cautious);
      const double gap = (cautious_field->routeCost(*bold) - cautious_cost) / cautious_cost;
      if (gap > best_gap) best_gap = gap, a = i, b = j;
    }
  }
  std::cout << absl::StrFormat("  from (%.1f, %.1f) to (%.1f, %.1f) m, %.1f m apart\n", at(a).x(),
                               at(a).y(), at(b).x(), at(b).y(), (at(b) - at(a)).norm());
  nlohmann::json routes = nlohmann::json::array();
  for (double lambda : {0.0, kCautiousLambda}) {
    v1::PlanPathRequest req;
    req.mutable_start()->set_x_m(first(*xi, a));
    req.mutable_start()->set_y_m(first(*yi, a));
    req.mutable_goal()->set_x_m(first(*xi, b));
    req.mutable_goal()->set_y_m(first(*yi, b));
    req.set_risk_weight(lambda);
    req.set_planner(v1::PLANNER_BIT_STAR);  // the most reliable near-optimum in bench_planners
    req.set_time_budget_s(o.plan_seconds);
    auto route = client.plan(req, o.plan_seconds + 30);
    if (!route.ok()) return failed("plan", route.status());
    const auto& rep = route->report();
    std::cout << absl::StrFormat(
        "  lambda %.1f: %s, length %.1f m, cost %.1f (grid optimum %.1f, ratio %.3f), max U %.2f, "
        "unknown %.0f%%\n",
        lambda, route->planner(), rep.length_m(), rep.cost(), rep.grid_optimal_cost(),
        rep.ratio_to_grid_optimum(), rep.max_uncertainty(), 100 * rep.unknown_fraction());
    auto j = routeJson(*route);
    j["risk_weight"] = lambda;
    routes.push_back(std::move(j));
    std::ofstream(out / absl::StrCat("route_lambda_", lambda, ".geojson"))
        << routeGeoJson(*route).dump() << "\n";
  }
  auto stopped = (*server)->stop();
  if (!stopped.ok() || *stopped != 0) {
    return failed("stop server", stopped.ok()
                                     ? absl::InternalError(absl::StrCat("exit code ", *stopped))
                                     : stopped.status());
  }

  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  nlohmann::json summary = {
      {"window_accuracy", window_accuracy},
      {"windows", estimates->size()},
      {"idle_windows", idle},
      {"mean_entropy_nats", mean_entropy},
      {"map_accuracy", map_accuracy},
      {"observed_cells", observed},
      {"map_ece_top_label", map_ece},
      {"map_reliability", reliability},
      {"route_length_m", routes[0]["length_m"]},
      {"route_cost", routes[0]["cost"]},
      {"routes", routes},
      {"training_test_metrics", training},
      {"model", model_dir},
      {"exports", exports},
      {"seconds", seconds},
  };
  std::ofstream(out / "summary.json") << summary.dump(2) << "\n";
  std::cout
      << "\nSummary\n"
      << absl::StrFormat("  window accuracy   %.3f over %d classified windows (%d idle)\n",
                         window_accuracy, scored, idle)
      << absl::StrFormat("  map accuracy      %.3f over %d observed cells\n", map_accuracy,
                         observed)
      << absl::StrFormat("  route (lambda 0)  %.1f m, cost %.1f, %.0f%% over unknown ground\n",
                         routes[0]["length_m"].get<double>(), routes[0]["cost"].get<double>(),
                         100 * routes[0]["unknown_fraction"].get<double>())
      << absl::StrFormat("  route (lambda 5)  %.1f m, cost %.1f, %.0f%% over unknown ground\n",
                         routes[1]["length_m"].get<double>(), routes[1]["cost"].get<double>(),
                         100 * routes[1]["unknown_fraction"].get<double>())
      << absl::StrFormat("  took %.0f s; outputs and summary.json in %s\n", seconds, out.string());
  return 0;
}

}  // namespace regolith::clients
