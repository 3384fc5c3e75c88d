#include "regolith/clients/Demo.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#include "DemoSteps.h"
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
using demo::MapScore;
using demo::StreamScore;

namespace {

int failed(const std::string& step, const absl::Status& s) {
  std::cerr << "demo: " << step << " failed: " << s << "\n";
  return 1;
}

}  // namespace

classifier::TrainingJob defaultModelCommand(const std::string& data, const std::string& out_dir,
                                            int epochs, std::uint64_t seed) {
  classifier::TrainingJob cmd;
  cmd.data = data;
  cmd.out_dir = out_dir;
  // One MC-dropout network, not the defaults' ensemble of three: a fleet server classifies
  // every rover's windows, and one network keeps a window at a third of the ensemble's cost.
  cmd.model.uq_method = "mc-dropout";
  cmd.model.filters = {16, 32};
  cmd.model.kernels = {8, 5};
  cmd.model.pool = 4;
  cmd.training.epochs = epochs;
  cmd.training.patience = 4;
  cmd.training.seed = seed;
  return cmd;
}

namespace {

// Step 1: a simulated site, its training traverses and one separate mission traverse.
struct SimulatedSite {
  SimulateOptions options;  // the training logs' (the site is the same for both)
  SimulateResult train, mission;
};

absl::StatusOr<SimulatedSite> simulateSite(const DemoOptions& o, const fs::path& out) {
  SimulatedSite site;
  site.options.out_dir = (out / "train").string();
  site.options.traverses = o.training_traverses;
  site.options.site.seed = o.seed;
  site.options.rover.seed = o.seed;
  auto train = simulate(site.options, std::cout);
  if (!train.ok()) return train.status();
  site.train = std::move(*train);
  SimulateOptions mission = site.options;
  mission.out_dir = (out / "mission").string();
  mission.traverses = 1;
  mission.waypoints_per_traverse = 5;
  mission.prefix = "mission";
  mission.rover.seed = o.seed + 1000;
  auto logs = simulate(mission, std::cout);
  if (!logs.ok()) return logs.status();
  site.mission = std::move(*logs);
  return site;
}

// Step 3: the real server on a free loopback port, its map covering the site.
absl::StatusOr<std::unique_ptr<ServerProcess>> startServer(const sim::SiteOptions& site,
                                                           const std::string& model_dir,
                                                           const fs::path& out) {
  return ServerProcess::start(
      findServerBinary(),
      {"--model", model_dir, "--map-origin",
       absl::StrCat(-site.width_m / 2, ",", -site.height_m / 2), "--map-size",
       absl::StrCat(site.width_m, ",", site.height_m), "--resolution",
       absl::StrCat(site.resolution_m), "--frame-body", site.body_crs, "--frame-lat",
       absl::StrCat(site.latitude0_deg), "--frame-lon", absl::StrCat(site.longitude0_deg)},
      (out / "server").string());
}

// summary.json: the figures of every step, for scripts and the README.
void writeSummaryJson(const fs::path& path, const StreamScore& stream, const MapScore& map,
                      const nlohmann::json& routes, const nlohmann::json& training,
                      const std::string& model_dir, const nlohmann::json& exports, double seconds) {
  const nlohmann::json summary = {
      {"window_accuracy", stream.window_accuracy},
      {"windows", stream.estimates},
      {"idle_windows", stream.idle},
      {"mean_entropy_nats", stream.mean_entropy},
      {"map_accuracy", map.accuracy},
      {"observed_cells", map.observed},
      {"map_ece_top_label", map.ece},
      {"map_reliability", map.reliability},
      {"route_length_m", routes[0]["length_m"]},
      {"route_cost", routes[0]["cost"]},
      {"routes", routes},
      {"training_test_metrics", training},
      {"model", model_dir},
      {"exports", exports},
      {"seconds", seconds},
  };
  std::ofstream(path) << summary.dump(2) << "\n";
}

void printSummary(const StreamScore& stream, const MapScore& map, const nlohmann::json& routes,
                  double seconds, const fs::path& out) {
  std::cout << "\nSummary\n"
            << absl::StrFormat("  window accuracy   %.3f over %d classified windows (%d idle)\n",
                               stream.window_accuracy, stream.scored, stream.idle)
            << absl::StrFormat("  map accuracy      %.3f over %d observed cells\n", map.accuracy,
                               map.observed);
  for (const auto& r : routes) {
    std::cout << absl::StrFormat(
        "  route (lambda %g)  %.1f m, cost %.1f, %.0f%% over unknown ground\n",
        r["risk_weight"].get<double>(), r["length_m"].get<double>(), r["cost"].get<double>(),
        100 * r["unknown_fraction"].get<double>());
  }
  std::cout << absl::StrFormat("  took %.0f s; outputs and summary.json in %s\n", seconds,
                               out.string());
}

// The command that runs the demo again on its own model and then serves the ground station.
std::string viewCommand(const DemoOptions& o, const std::string& model_dir) {
  std::error_code ec;
  fs::path self = fs::read_symlink("/proc/self/exe", ec);
  if (ec) self = "regolith";
  return absl::StrCat(self.string(), " demo --out ", o.out_dir, " --model ", model_dir, " --seed ",
                      o.seed, " --view");
}

}  // namespace

int runDemo(const DemoOptions& o) {
  const auto t_start = std::chrono::steady_clock::now();
  const fs::path out(o.out_dir);
  fs::create_directories(out);
  std::cout << "Regolith demo -> " << fs::absolute(out).string() << "\n";

  std::cout << "[1/6] simulating site and logs\n";
  auto site = simulateSite(o, out);
  if (!site.ok()) return failed("simulate", site.status());

  // 2. A small 1-D CNN with MC dropout, unless a bundle is given.
  std::string model_dir = o.model_dir;
  nlohmann::json training = nullptr;
  if (model_dir.empty()) {
    std::cout
        << "[2/6] training a 1-D CNN + MC dropout (fused IMU + wheels, window 400, step 100)\n";
    model_dir = (out / "model").string();
    auto trained = classifier::trainBundle(
        defaultModelCommand((out / "train" / "logs").string(), model_dir, o.epochs, o.seed),
        std::cout);
    if (!trained.ok()) return failed("train", trained.status());
    classifier::printMetrics(std::cout, trained->test, trained->class_names);
    training = classifier::metricsJson(trained->test, trained->class_names);
  } else {
    std::cout << "[2/6] using model " << model_dir << "\n";
  }

  // 3. The real server on a free loopback port.
  std::cout << "[3/6] starting regolith-server on loopback\n";
  auto server = startServer(site->options.site, model_dir, out);
  if (!server.ok()) return failed("start server", server.status());
  RegolithClient client((*server)->address());
  if (auto s = client.waitReady(30); !s.ok()) return failed("connect", s);
  std::cout << "  listening on " << (*server)->address() << "\n";

  // 4. Stream the mission log and score the estimates against ground truth.
  std::cout << "[4/6] streaming the mission log\n";
  auto mission = telemetry::readLabelledCsv(site->mission.logs.front(), site->mission.class_names);
  if (!mission.ok()) return failed("read mission", mission.status());
  auto stream = demo::streamMission(client, *mission);
  if (!stream.ok()) return failed("stream", stream.status());

  // 5. The map: accuracy on observed cells against the site's ground truth, and exports.
  std::cout << "[5/6] fetching and exporting the map\n";
  auto map = demo::scoreMap(client, site->train.ground_truth);
  if (!map.ok()) return failed("score the map", map.status());
  auto exports = demo::exportEverything(client, out);
  if (!exports.ok()) return failed("export", exports.status());

  // 6. Routes where caution changes the answer: lambda 0 takes the short cut over unknown
  // ground, lambda 5 the known track.
  std::cout << "[6/6] planning routes\n";
  auto track = demo::trackOf(*mission);
  if (!track.ok()) return failed("mission pose", track.status());
  auto ends = demo::routeEnds(*track, (out / "map.tif").string());
  if (!ends.ok()) return failed("route ends", ends.status());
  const auto& [from, to] = *ends;
  std::cout << absl::StrFormat("  from (%.1f, %.1f) to (%.1f, %.1f) m, %.1f m apart\n", from.x(),
                               from.y(), to.x(), to.y(), (to - from).norm());
  auto routes = demo::planBothWays(client, from, to, o.plan_seconds, out);
  if (!routes.ok()) return failed("plan", routes.status());

  const double seconds =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - t_start).count();
  writeSummaryJson(out / "summary.json", *stream, *map, *routes, training, model_dir, *exports,
                   seconds);
  printSummary(*stream, *map, *routes, seconds, out);
  const int view_rc = o.view ? o.view((*server)->address()) : 0;
  auto stopped = (*server)->stop();
  if (!stopped.ok() || *stopped != 0) {
    return failed("stop server", stopped.ok()
                                     ? absl::InternalError(absl::StrCat("exit code ", *stopped))
                                     : stopped.status());
  }
  if (!o.view) {
    std::cout << "\nSee this map in the browser ground station (serves until Ctrl-C):\n  "
              << viewCommand(o, model_dir) << "\n";
  }
  return view_rc;
}

}  // namespace regolith::clients
