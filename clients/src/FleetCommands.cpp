#include "FleetCommands.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <cstdlib>
#include <fstream>
#include <iostream>

#include "CliOutput.h"
#include "ResearchFlags.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/sim/Rover.h"
#include "regolith/sim/Site.h"

namespace regolith::clients {
absl::Status connectionDefaults(int argc, char** argv, std::string& server, ConnectionOptions& o,
                                bool* server_given) {
  server = "127.0.0.1:50051";
  if (server_given) *server_given = false;
  std::string config;
  if (const char* env = std::getenv("REGOLITH_CONFIG"); env && *env) config = env;
  for (int i = 1; i < argc; ++i) {
    const std::string arg = argv[i];
    if (arg == "--config" && i + 1 < argc) config = argv[i + 1];
    if (arg.rfind("--config=", 0) == 0) config = arg.substr(9);
  }
  if (!config.empty()) {
    std::ifstream probe(config);
    if (!probe) {
      return absl::NotFoundError(absl::StrCat("config ", config, ": cannot read the file"));
    }
    YAML::Node root;
    try {
      root = YAML::LoadFile(config);
    } catch (const YAML::Exception& e) {
      return absl::InvalidArgumentError(absl::StrCat("config ", config, ": ", e.what()));
    }
    if (!root.IsNull() && !root.IsMap()) {
      return absl::InvalidArgumentError(absl::StrCat("config ", config, ": not a YAML map"));
    }
    const std::pair<const char*, std::string*> keys[] = {
        {"server", &server},          {"token", &o.token},
        {"tls_ca", &o.tls_ca_file},   {"tls_cert", &o.tls_cert_file},
        {"tls_key", &o.tls_key_file}, {"tls_server_name", &o.tls_server_name}};
    for (const auto& kv : root) {
      const std::string key = kv.first.Scalar();
      const auto known = std::find_if(std::begin(keys), std::end(keys),
                                      [&](const auto& k) { return key == k.first; });
      if (known == std::end(keys)) {
        return absl::InvalidArgumentError(
            absl::StrCat("config ", config, ": unknown key '", key,
                         "' (known: server, token, tls_ca, tls_cert, tls_key, tls_server_name)"));
      }
      if (!kv.second.IsScalar()) {
        return absl::InvalidArgumentError(
            absl::StrCat("config ", config, ": '", key, "' must be a single value"));
      }
      *known->second = kv.second.Scalar();
      if (known->second == &server && server_given) *server_given = true;
    }
  }
  if (const char* env = std::getenv("REGOLITH_SERVER"); env && *env) {
    server = env;
    if (server_given) *server_given = true;
  }
  if (const char* env = std::getenv("REGOLITH_TOKEN"); env && *env) o.token = env;
  return absl::OkStatus();
}

void addConnectionFlags(CLI::App* command, std::string& server, ConnectionOptions& o) {
  command->add_option("--server", server, "server address host:port ($REGOLITH_SERVER)")
      ->capture_default_str();
  command->add_option("--token", o.token, "bearer token ($REGOLITH_TOKEN; better: the config)");
  command->add_option("--tls-ca", o.tls_ca_file, "CA certificate (PEM): connect with TLS");
  command->add_option("--tls-cert", o.tls_cert_file, "client certificate (PEM), mutual TLS");
  command->add_option("--tls-key", o.tls_key_file, "client private key (PEM), mutual TLS");
  command->add_option("--tls-server-name", o.tls_server_name,
                      "name to expect in the server's certificate (default: the host)");
}

FleetCommands::FleetCommands(CLI::App& app, std::string& server,
                             const ConnectionOptions& connection, std::string& json_path)
    : server_(server), connection_(connection), json_path_(json_path) {
  models_ = app.add_subcommand("models", "the server's model library");
  models_->require_subcommand(1);
  models_list_ = models_->add_subcommand("list", "bundles in the server's --model-dir");
  models_list_->add_option("--json", json_path_, "write the list as JSON ('-': stdout)");
  models_load_ = models_->add_subcommand("load", "switch the active model (no restart)");
  models_load_->add_option("name", model_name_, "bundle directory name in --model-dir")->required();
  models_load_->add_option("--json", json_path_, "write the loaded model as JSON");
  models_load_
      ->add_option("--novelty-false-alarm", load_false_alarm_,
                   "the share of validation windows this model's novelty threshold flags, from "
                   "the quantiles its bundle keeps (unset: the server's share, or the bundle's)")
      ->check(noveltyShares());

  metrics_ = app.add_subcommand("metrics", "throughput, latency, queues and streams");
  metrics_->add_option("--json", json_path_, "write the metrics as JSON ('-': stdout)");

  CLI::App* map = app.get_subcommand("map");
  watch_ = map->add_subcommand("watch", "print the map's changed tiles as they happen");
  watch_->add_option("--seconds", watch_seconds_, "stop after this long (0: until Ctrl-C)")
      ->capture_default_str();
  watch_->add_option("--interval-ms", watch_interval_ms_, "at most one update per interval")
      ->capture_default_str();
  watch_->add_option("--tile", watch_tile_cells_, "tile size [cells], a multiple of 32")
      ->capture_default_str();
  watch_->add_option("--json", json_path_, "write one JSON object per update (JSON lines)");
  reset_ = map->add_subcommand("reset", "drop every fused estimate (memory and store)");
  reset_->add_flag("--yes", confirm_, "really reset (the map cannot be recovered)");

  stream_ = app.add_subcommand(
      "stream", "drive a simulated rover and stream its telemetry (real time by default)");
  stream_->add_option("--rover-id", rover_id_)->capture_default_str();
  stream_->add_option("--seconds", stream_seconds_, "telemetry to send [s]")->capture_default_str();
  stream_->add_option("--speed", stream_speed_, "1 = real time, 0 = as fast as possible")
      ->capture_default_str();
  stream_->add_option("--from", stream_from_, "start x,y [m] (default: the map's south-west)")
      ->expected(2)
      ->delimiter(',');
  stream_->add_option("--to", stream_to_, "goal x,y [m] (default: the map's north-east)")
      ->expected(2)
      ->delimiter(',');
  stream_->add_option("--seed", stream_seed_, "site and noise seed")->capture_default_str();
  stream_->add_option("--json", json_path_, "write a summary as JSON");

  loadtest_ = app.add_subcommand(
      "loadtest", "N simulated rovers at 100 Hz against one server: latency, drops, throughput");
  loadtest_->add_option("--model", load_.model_dir,
                        "bundle for the started server (default: train the demo's model)");
  loadtest_->add_option("--rovers", rovers_text_, "rover counts, e.g. 50,100,200 (one run each)")
      ->capture_default_str();
  loadtest_->add_option("--seconds", load_.seconds, "telemetry per rover [s]")
      ->capture_default_str();
  loadtest_->add_option("--speed", load_.speed, "1 = real time, 0 = as fast as possible")
      ->capture_default_str();
  loadtest_->add_option("--chunk", load_.chunk_samples, "samples per chunk")->capture_default_str();
  loadtest_->add_option("--p99-target-ms", load_.p99_target_ms)->capture_default_str();
  loadtest_->add_option("--out", load_.work_dir, "work folder")->capture_default_str();
  loadtest_->add_option("--server-arg", load_.server_args,
                        "extra flag for the started server (repeatable)");
  loadtest_->add_option("--json", json_path_, "write the results as JSON ('-': stdout)");
  loadtest_->add_flag("--into-durable-map", load_.allow_durable_map,
                      "stream simulated rovers even into a server whose map is on disk "
                      "(--data-dir); they stay in it");
}

std::vector<CLI::App*> FleetCommands::clientCommands() const {
  return {models_list_, models_load_, metrics_, watch_, reset_, stream_, loadtest_};
}

int FleetCommands::run() {
  if (*models_list_ || *models_load_) return runModels();
  if (*metrics_) return runMetrics();
  if (*watch_) return runWatch();
  if (*reset_) return runReset();
  if (*stream_) return runStream();
  if (*loadtest_) {
    load_.connection = connection_;
    // Without an address (--server, the config or $REGOLITH_SERVER) the load test starts its
    // own server on loopback.
    load_.server = loadtest_->count("--server") || server_given_ ? server_ : std::string();
    load_.rovers.clear();
    for (absl::string_view part : absl::StrSplit(rovers_text_, ',')) {
      int n = 0;
      if (!absl::SimpleAtoi(part, &n) || n < 1) {
        return report(
            absl::InvalidArgumentError(absl::StrCat("--rovers: '", part, "' is not a count >= 1")),
            "loadtest");
      }
      load_.rovers.push_back(n);
    }
    auto result = runLoadTest(load_, std::cout);
    if (!result.ok()) return report(result.status(), "loadtest");
    std::cout << "largest rover count with p99 < " << load_.p99_target_ms
              << " ms and no dropped windows: " << (*result)["largest_passing_rovers"] << "\n";
    writeJson(json_path_, *result);
    return 0;
  }
  return -1;
}

int FleetCommands::runModels() {
  RegolithClient client(server_, connection_);
  if (*models_load_) {
    v1::LoadModelRequest request;
    request.set_name(model_name_);
    request.set_novelty_false_alarm(load_false_alarm_);
    auto m = client.loadModel(request);
    if (!m.ok()) return report(m.status(), "models load");
    std::cout << absl::StrFormat("active model: %s (%s, %s %s, generation %d)\n", m->name(),
                                 m->model_id(), m->architecture(), m->uq_method(), m->generation());
    if (m->has_novelty_threshold()) {
      std::cout << noveltyShareText(m->novelty_false_alarm()) << "\n";
    }
    writeJson(json_path_, protoToJson(*m));
    return 0;
  }
  auto list = client.listModels();
  if (!list.ok()) return report(list.status(), "models list");
  std::cout << absl::StrFormat("%-2s %-24s %-10s %-12s %7s %7s %9s\n", "", "NAME", "ARCH", "UQ",
                               "WINDOW", "STEP", "ACCURACY");
  for (const auto& m : list->models()) {
    // Bundles record the held-out figure as test_accuracy; older ones as accuracy.
    auto acc = m.metrics().find("test_accuracy");
    if (acc == m.metrics().end()) acc = m.metrics().find("accuracy");
    std::cout << absl::StrFormat(
        "%-2s %-24s %-10s %-12s %7d %7d %9s\n", m.name() == list->active() ? "*" : "", m.name(),
        m.architecture(), m.uq_method(), m.window_samples(), m.step_samples(),
        acc == m.metrics().end() ? "-" : absl::StrFormat("%.3f", acc->second));
  }
  writeJson(json_path_, protoToJson(*list));
  return 0;
}

int FleetCommands::runMetrics() {
  RegolithClient client(server_, connection_);
  auto m = client.metrics();
  if (!m.ok()) return report(m.status(), "metrics");
  std::cout << absl::StrFormat(
      "uptime          %.0f s\n"
      "streams         %d active, %d total, %d failed\n"
      "windows         %d (%d fused), %.1f /s\n"
      "samples         %d, %.0f /s\n"
      "latency         p50 %.2f ms, p90 %.2f ms, p99 %.2f ms, max %.2f ms\n"
      "inference       %d threads, %d batches of %.2f windows, queue %d / %d, %d waits\n"
      "map             version %d, %d observed cells, %.1f MB\n"
      "requests        %d plans, %d exports, %d model switches\n",
      m->uptime_s(), m->active_streams(), m->streams_total(), m->streams_failed(),
      m->windows_total(), m->estimates_fused(), m->windows_per_s(), m->samples_total(),
      m->samples_per_s(), m->latency_p50_ms(), m->latency_p90_ms(), m->latency_p99_ms(),
      m->latency_max_ms(), m->inference_threads(), m->batches_total(), m->mean_batch_windows(),
      m->inference_queue_depth(), m->inference_queue_capacity(), m->queue_full_waits(),
      m->map_version(), m->observed_cells(), m->map_bytes() / 1e6, m->plans_total(),
      m->exports_total(), m->model_switches());
  writeJson(json_path_, protoToJson(*m));
  return 0;
}

int FleetCommands::runWatch() {
  RegolithClient client(server_, connection_);
  v1::WatchMapRequest request;
  request.set_interval_ms(static_cast<std::uint32_t>(std::max(0, watch_interval_ms_)));
  request.set_tile_size_cells(static_cast<std::uint32_t>(std::max(0, watch_tile_cells_)));
  std::uint64_t updates = 0;
  const auto s = client.watchMap(
      request,
      [&](const v1::MapUpdate& u) {
        ++updates;
        int observed = 0;
        for (const auto& t : u.tiles()) {
          for (const auto& l : t.layers()) {
            if (l.layer() != v1::MAP_LAYER_OBSERVATION_COUNT) continue;
            for (float v : l.values()) observed += v > 0;
          }
        }
        std::cout << absl::StrFormat("map version %d: %d %s tiles (%d observed cells in them)%s\n",
                                     u.map_version(), u.tiles_size(),
                                     u.initial() ? "initial" : "changed", observed,
                                     u.reset() ? ", map was reset" : "");
        std::cout.flush();
        if (!json_path_.empty()) {
          // JSON lines: one update per line, tile positions and geometry only.
          v1::MapUpdate brief = u;
          for (auto& t : *brief.mutable_tiles()) t.clear_layers();
          writeJsonLine(json_path_, protoToJson(brief));
        }
        return true;
      },
      watch_seconds_);
  if (!s.ok()) return report(s, "map watch");
  std::cout << updates << " updates\n";
  return 0;
}

int FleetCommands::runReset() {
  if (!confirm_) {
    return report(absl::FailedPreconditionError(
                      "this drops every estimate of the live map; run again with --yes "
                      "(save a snapshot first with `regolith map save NAME`)"),
                  "map reset");
  }
  RegolithClient client(server_, connection_);
  auto r = client.resetMap();
  if (!r.ok()) return report(r.status(), "map reset");
  std::cout << absl::StrFormat("map reset: version %d, %d stored observations deleted\n",
                               r->map_version(), r->observations_deleted());
  return 0;
}

int FleetCommands::runStream() {
  RegolithClient client(server_, connection_);
  auto info = client.info();
  if (!info.ok()) return report(info.status(), "stream");
  const auto& g = info->map().geometry();
  const double width = g.columns() * g.resolution_m(), height = g.rows() * g.resolution_m();
  sim::SiteOptions site_options;
  site_options.width_m = width;
  site_options.height_m = height;
  site_options.resolution_m = g.resolution_m();
  site_options.seed = stream_seed_;
  auto site = sim::Site::generate(site_options);
  if (!site.ok()) return report(site.status(), "stream");
  // The simulated site is centred on the map's origin; the map may sit elsewhere.
  const sim::Position centre(g.min_x_m() + width / 2, g.min_y_m() + height / 2);
  const sim::Position from = stream_from_.size() == 2
                                 ? sim::Position(stream_from_[0], stream_from_[1])
                                 : centre + sim::Position(-0.4 * width, -0.4 * height);
  const sim::Position to = stream_to_.size() == 2
                               ? sim::Position(stream_to_[0], stream_to_[1])
                               : centre + sim::Position(0.4 * width, 0.4 * height);
  sim::RoverOptions rover;
  rover.seed = stream_seed_;
  rover.wheels =
      info->model().wheel_count() > 0 ? static_cast<int>(info->model().wheel_count()) : 4;
  auto log = sim::simulateTraverse(*site, {from - centre, to - centre}, rover);
  // Back into map coordinates.
  const auto x = log.columnIndices({"x_m", "y_m"});
  if (!x.ok()) return report(x.status(), "stream");
  for (Eigen::Index i = 0; i < log.sampleCount(); ++i) {
    log.values((*x)[0], i) += centre.x();
    log.values((*x)[1], i) += centre.y();
  }
  auto chunks = api::chunksFromRecording(log, rover_id_, rover.wheels, 10);
  if (!chunks.ok()) return report(chunks.status(), "stream");
  const std::size_t keep = std::min<std::size_t>(
      chunks->size(), static_cast<std::size_t>(std::ceil(stream_seconds_ * 10)));
  chunks->resize(keep);
  std::cout << absl::StrFormat("streaming %.0f s of simulated telemetry as %s at %s\n", keep / 10.0,
                               rover_id_,
                               stream_speed_ > 0 ? absl::StrFormat("%gx real time", stream_speed_)
                                                 : std::string("full speed"));
  std::map<std::string, int> classes;
  std::uint64_t fused = 0;
  const auto t0 = std::chrono::steady_clock::now();
  auto estimates = client.stream(*chunks, {stream_speed_}, [&](const v1::TerrainEstimate& e) {
    ++classes[e.idle() ? std::string("(idle)") : e.predicted_class_name()];
    fused += e.fused_cells();
    std::cout << absl::StrFormat(
        "window %4d  (%7.2f, %7.2f) m  %-6s H=%.3f  MI=%.4f  cells %d\n", e.window_index(),
        e.position().x_m(), e.position().y_m(), e.idle() ? "idle" : e.predicted_class_name(),
        e.predictive_entropy_nats(), e.mutual_information_nats(), e.fused_cells());
  });
  if (!estimates.ok()) return report(estimates.status(), "stream");
  const double wall = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  std::cout << absl::StrFormat("%d estimates in %.1f s, %d cell updates\n", estimates->size(), wall,
                               fused);
  writeJson(json_path_, {{"rover_id", rover_id_},
                         {"estimates", estimates->size()},
                         {"seconds", wall},
                         {"cell_updates", fused},
                         {"classes", classes}});
  return 0;
}

}  // namespace regolith::clients
