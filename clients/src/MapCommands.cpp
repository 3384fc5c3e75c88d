// The ground-station commands that ask a server about its map: info, replay, map get | export |
// save | snapshots. `plan` is in PlanCommand.cpp.
#include "MapCommands.h"

#include <iostream>
#include <map>

#include "CliOutput.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "regolith/api/Conversions.h"
#include "regolith/clients/MapSelection.h"
#include "regolith/mapping/Export.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/telemetry/LabelledCsv.h"

namespace regolith::clients {

MapCommands::MapCommands(CLI::App& app, std::string& server, const ConnectionOptions& connection,
                         std::string& json_path)
    : server_(server), connection_(connection), json_path_(json_path) {
  addReplay(app);
  addMap(app);
  addPlan(app);
  addInfo(app);
}

std::vector<CLI::App*> MapCommands::clientCommands() const {
  return {replay_, map_get_, map_export_, map_save_, map_snapshots_, plan_, info_};
}

void MapCommands::addReplay(CLI::App& app) {
  replay_ = app.add_subcommand("replay",
                               "stream a labelled-csv log to the server and print the estimates");
  replay_->add_option("--log", log_path_)->required();
  replay_->add_option("--rover-id", rover_id_)->capture_default_str();
  replay_->add_option("--speed", speed_, "1 = real time, 0 = as fast as possible")
      ->capture_default_str();
  replay_->add_option("--chunk", chunk_samples_, "samples per chunk")->capture_default_str();
  replay_->add_option("--json", json_path_, "write the estimates as JSON");
}

void MapCommands::addMap(CLI::App& app) {
  map_ = app.add_subcommand("map", "read or export the server's map");
  map_->require_subcommand(1);
  map_get_ = map_->add_subcommand("get", "print a summary of the map's layers");
  map_export_ = map_->add_subcommand("export", "export the map to a file");
  map_export_
      ->add_option("--format", format_,
                   "geotiff, cog, png, png-cost, png-entropy, octomap (ColorOcTree by class), "
                   "octomap-cost, or terrain-octree (class evidence per node)")
      ->capture_default_str();
  map_export_->add_option("--out", out_path_)->required();
  map_export_
      ->add_option("--compression", compression_,
                   "GeoTIFF / COG tile codec: deflate (opens everywhere), zstd (several times "
                   "faster to write), lzw or none")
      ->capture_default_str();
  map_export_->add_option("--compression-level", compression_level_,
                          "DEFLATE 1-12, ZSTD 1-22; 0 = the fastest");
  map_get_->add_option("--json", json_path_, "write the layers as JSON");
  for (auto* command : {map_get_, map_export_}) {
    command
        ->add_option("--region", region_values_,
                     "MIN_X,MIN_Y,MAX_X,MAX_Y in map metres (default: the whole map)")
        ->delimiter(',');
    command
        ->add_option("--layers", layer_names_,
                     "comma-separated layers (GeoTIFF / COG exports, map get): " + layerNames())
        ->delimiter(',');
  }
  map_get_->add_option("--snapshot", snapshot_name_,
                       "read a saved snapshot instead of the live map");
  map_export_->add_option("--snapshot", snapshot_name_,
                          "export a saved snapshot instead of the live map");
  map_save_ =
      map_->add_subcommand("save", "save the live map as a named snapshot (server --data-dir)");
  map_save_->add_option("name", snapshot_name_, "1-64 of [A-Za-z0-9._-]")->required();
  map_save_->add_flag("--overwrite", overwrite_, "replace a snapshot of that name");
  map_snapshots_ = map_->add_subcommand("snapshots", "list the server's named snapshots");
  map_snapshots_->add_option("--json", json_path_, "write the list as JSON");
}

void MapCommands::addInfo(CLI::App& app) {
  info_ = app.add_subcommand("info", "server version, model and map frame");
  info_->add_option("--json", json_path_, "write the server info as JSON ('-': stdout)");
}

template <typename Request>
absl::Status MapCommands::select(Request& req) const {
  auto region = regionFromValues(region_values_);
  if (!region.ok()) return region.status();
  *req.mutable_region() = *region;
  auto layers = layersFromNames(layer_names_);
  if (!layers.ok()) return layers.status();
  for (auto l : *layers) req.add_layers(l);
  return absl::OkStatus();
}

int MapCommands::run() {
  const bool mine =
      *replay_ || *map_get_ || *map_export_ || *map_save_ || *map_snapshots_ || *plan_ || *info_;
  if (!mine) return -1;
  RegolithClient client(server_, connection_);
  for (auto command :
       {&MapCommands::runInfo, &MapCommands::runReplay, &MapCommands::runSnapshots,
        &MapCommands::runMapGet, &MapCommands::runMapExport, &MapCommands::runPlan}) {
    if (const int rc = (this->*command)(client); rc >= 0) return rc;
  }
  return -1;
}

int MapCommands::runInfo(RegolithClient& client) {
  if (*info_) {
    auto i = client.info();
    if (!i.ok()) return report(i.status(), "info");
    const auto& members = i->model().member_front_ends();
    const std::string front_end = !members.empty()                 ? absl::StrJoin(members, " / ")
                                  : i->model().front_end().empty() ? "raw"
                                                                   : i->model().front_end();
    std::cout << "server " << i->version() << "\nmodel  " << i->model().name() << " = "
              << i->model().model_id() << " (" << i->model().architecture() << " on " << front_end
              << ", " << i->model().uq_method() << ", window " << i->model().window_samples()
              << " @ " << i->model().sample_rate_hz() << " Hz, M = " << i->model().mc_samples()
              << ")\n";
    if (!i->model().created_by().empty()) {
      std::cout << "  made by " << i->model().created_by() << " at " << i->model().created_utc()
                << " from " << i->model().dataset() << "\n";
    }
    // The proto map has no order: sorted, so every call prints the same lines.
    const std::map<std::string, double> metrics(i->model().metrics().begin(),
                                                i->model().metrics().end());
    for (const auto& [k, v] : metrics) std::cout << "  " << k << " = " << v << "\n";
    if (i->model().has_novelty_threshold()) {
      std::cout << "  " << noveltyShareText(i->model().novelty_false_alarm()) << "\n";
    }
    std::cout << "map    frame " << i->map().frame_name() << ", " << i->map().geometry().columns()
              << " x " << i->map().geometry().rows() << " cells of "
              << i->map().geometry().resolution_m() << " m, version " << i->map().version() << ", "
              << i->map().observed_cells() << " observed cells\n";
    if (auto h = client.health(); h.ok()) {
      std::cout << "health " << grpc::health::v1::HealthCheckResponse::ServingStatus_Name(*h)
                << "\n";
    }
    if (auto services = client.listServices(); services.ok()) {
      std::cout << "services";
      for (const auto& name : *services) std::cout << " " << name;
      std::cout << "\n";
    }
    writeJson(json_path_, protoToJson(*i));
    return 0;
  }
  return -1;
}

int MapCommands::runReplay(RegolithClient& client) {
  if (*replay_) {
    auto info_r = client.info();
    if (!info_r.ok()) return report(info_r.status(), "replay");
    const auto& names = info_r->model().class_names();
    auto log = regolith::telemetry::readLabelledCsv(log_path_, {names.begin(), names.end()});
    if (!log.ok()) return report(log.status(), "replay");
    const int wheels =
        info_r->model().wheel_count() > 0 ? static_cast<int>(info_r->model().wheel_count()) : 4;
    auto chunks = api::chunksFromRecording(*log, rover_id_, wheels, chunk_samples_);
    if (!chunks.ok()) return report(chunks.status(), "replay");
    nlohmann::json all = nlohmann::json::array();
    auto estimates = client.stream(*chunks, {speed_}, [&](const v1::TerrainEstimate& e) {
      if (e.idle()) {  // standing still: not classified (TerrainEstimate.idle)
        std::cout << absl::StrFormat("window %4d  t %8.2f s  (%7.2f, %7.2f) m  idle\n",
                                     e.window_index(), e.span().end_ns() * 1e-9, e.position().x_m(),
                                     e.position().y_m());
        all.push_back({{"window_index", e.window_index()},
                       {"start_ns", e.span().start_ns()},
                       {"end_ns", e.span().end_ns()},
                       {"x_m", e.position().x_m()},
                       {"y_m", e.position().y_m()},
                       {"idle", true}});
        return;
      }
      std::cout << absl::StrFormat(
          "window %4d  t %8.2f s  (%7.2f, %7.2f) m  %-6s p=%.2f  H=%.3f  MI=%.4f  cells %d\n",
          e.window_index(), e.span().end_ns() * 1e-9, e.position().x_m(), e.position().y_m(),
          e.predicted_class_name(), e.class_probabilities(static_cast<int>(e.predicted_class())),
          e.predictive_entropy_nats(), e.mutual_information_nats(), e.fused_cells());
      all.push_back({{"window_index", e.window_index()},
                     {"start_ns", e.span().start_ns()},
                     {"end_ns", e.span().end_ns()},
                     {"x_m", e.position().x_m()},
                     {"y_m", e.position().y_m()},
                     {"predicted_class", e.predicted_class_name()},
                     {"class_probabilities", std::vector<float>(e.class_probabilities().begin(),
                                                                e.class_probabilities().end())},
                     {"predictive_entropy_nats", e.predictive_entropy_nats()},
                     {"mutual_information_nats", e.mutual_information_nats()},
                     {"idle", false}});
    });
    if (!estimates.ok()) return report(estimates.status(), "replay");
    std::cout << estimates->size() << " estimates\n";
    writeJson(json_path_, all);
    return 0;
  }
  return -1;
}

int MapCommands::runSnapshots(RegolithClient& client) {
  if (*map_save_) {
    auto saved = client.saveSnapshot(snapshot_name_, overwrite_);
    if (!saved.ok()) return report(saved.status(), "map save");
    std::cout << absl::StrFormat("saved snapshot %s: map version %d, %d observed cells, %d bytes\n",
                                 saved->name(), saved->map_version(), saved->observed_cells(),
                                 saved->size_bytes());
    return 0;
  }
  if (*map_snapshots_) {
    auto list = client.listSnapshots();
    if (!list.ok()) return report(list.status(), "map snapshots");
    nlohmann::json j = nlohmann::json::array();
    std::cout << absl::StrFormat("%-24s %8s %14s %12s %s\n", "name", "version", "observed cells",
                                 "bytes", "saved (UTC)");
    for (const auto& e : list->snapshots()) {
      const auto when = absl::FormatTime(
          "%Y-%m-%d %H:%M:%S", absl::FromUnixMillis(e.saved_unix_ms()), absl::UTCTimeZone());
      std::cout << absl::StrFormat("%-24s %8d %14d %12d %s\n", e.name(), e.map_version(),
                                   e.observed_cells(), e.size_bytes(), when);
      j.push_back({{"name", e.name()},
                   {"map_version", e.map_version()},
                   {"observed_cells", e.observed_cells()},
                   {"size_bytes", e.size_bytes()},
                   {"saved_unix_ms", e.saved_unix_ms()}});
    }
    writeJson(json_path_, j);
    return 0;
  }
  return -1;
}

int MapCommands::runMapGet(RegolithClient& client) {
  if (*map_get_) {
    v1::GetMapRequest req;
    req.set_snapshot(snapshot_name_);
    if (auto s = select(req); !s.ok()) return report(s, "map get");
    if (req.layers().empty()) {
      for (auto l : {v1::MAP_LAYER_COST, v1::MAP_LAYER_ENTROPY, v1::MAP_LAYER_OBSERVATION_COUNT})
        req.add_layers(l);
    }
    auto m = client.getMap(req);
    if (!m.ok()) return report(m.status(), "map get");
    std::cout << absl::StrFormat(
        "map version %d, frame %s, %d x %d cells of %.2f m from (%.1f, %.1f) m\n", m->map_version(),
        m->frame_name(), m->geometry().columns(), m->geometry().rows(),
        m->geometry().resolution_m(), m->geometry().min_x_m(), m->geometry().min_y_m());
    nlohmann::json j = {{"map_version", m->map_version()}, {"layers", nlohmann::json::object()}};
    for (const auto& layer : m->layers()) {
      double sum = 0, lo = INFINITY, hi = -INFINITY;
      int n = 0;
      for (float v : layer.values()) {
        if (std::isnan(v)) continue;
        sum += v, lo = std::min<double>(lo, v), hi = std::max<double>(hi, v), ++n;
      }
      std::cout << absl::StrFormat("  %-18s %8d valid cells  mean %.3f  min %.3f  max %.3f\n",
                                   layer.name(), n, n ? sum / n : 0.0, n ? lo : 0.0, n ? hi : 0.0);
      j["layers"][layer.name()] = {{"valid_cells", n}, {"mean", n ? sum / n : 0.0}};
    }
    writeJson(json_path_, j);
    return 0;
  }
  return -1;
}

int MapCommands::runMapExport(RegolithClient& client) {
  if (*map_export_) {
    v1::ExportMapRequest req;
    req.set_snapshot(snapshot_name_);
    if (auto s = select(req); !s.ok()) return report(s, "map export");
    const std::map<std::string, v1::ExportFormat> formats = {
        {"geotiff", v1::EXPORT_FORMAT_GEOTIFF},
        {"cog", v1::EXPORT_FORMAT_COG},
        {"png", v1::EXPORT_FORMAT_PNG},
        {"png-cost", v1::EXPORT_FORMAT_PNG_COST},
        {"png-entropy", v1::EXPORT_FORMAT_PNG_ENTROPY},
        {"octomap", v1::EXPORT_FORMAT_OCTOMAP},
        {"octomap-cost", v1::EXPORT_FORMAT_OCTOMAP_COST},
        {"terrain-octree", v1::EXPORT_FORMAT_TERRAIN_OCTREE}};
    const auto f = formats.find(format_);
    if (f == formats.end()) {
      return report(absl::InvalidArgumentError(
                        "--format must be geotiff, cog, png, png-cost, png-entropy, octomap, "
                        "octomap-cost or terrain-octree"),
                    "map export");
    }
    req.set_format(f->second);
    req.set_with_sidecars(true);  // the legend and the category names travel with the file
    const auto codec = regolith::mapping::parseTiffCompression(compression_);
    if (!codec.ok()) {
      return report(
          absl::InvalidArgumentError(absl::StrCat("--compression: ", codec.status().message())),
          "map export");
    }
    req.set_compression(regolith::api::protoCompression(*codec));
    req.set_compression_level(compression_level_);
    if (route_cost_) {
      auto* pricing = req.mutable_pricing();
      pricing->set_risk_weight(risk_);
      pricing->set_cvar_alpha(cvar_alpha_);
      // CLI11 checked the names (IsMember).
      pricing->set_unknown_cells(regolith::api::protoUnknownCells(
          *regolith::planner::unknownCellPolicyFromName(unknown_policy_)));
      pricing->set_novel_cells(regolith::api::protoNovelCells(
          *regolith::planner::novelCellPolicyFromName(novel_policy_)));
    }
    auto bytes = client.exportMap(req, out_path_, [](std::uint64_t got, std::uint64_t total) {
      std::cerr << absl::StrFormat("\r  %d / %d bytes", got, total);
    });
    std::cerr << "\n";
    if (!bytes.ok()) return report(bytes.status(), "map export");
    std::cout << "wrote " << out_path_ << " (" << *bytes << " bytes)\n";
    return 0;
  }
  return -1;
}

}  // namespace regolith::clients
