#include "regolith/server/ServerConfig.h"

#include <cmath>

#include "regolith/Version.h"
#include "regolith/classifier/Novelty.h"
#include "regolith/server/YamlConfig.h"

namespace regolith::server {

mapping::GridGeometry MapConfig::geometry() const {
  mapping::GridGeometry g;
  g.origin_m = {origin_m[0], origin_m[1]};
  g.resolution_m = resolution_m;
  g.columns = static_cast<int>(std::ceil(size_m[0] / resolution_m));
  g.rows = static_cast<int>(std::ceil(size_m[1] / resolution_m));
  return g;
}

absl::Status ServerConfig::validate() const {
  if (models.model.empty()) {
    return absl::InvalidArgumentError(
        "--model is required (a bundle directory or a name in --model-dir)");
  }
  if (!(map.resolution_m > 0) || map.size_m.size() != 2 || !(map.size_m[0] > 0) ||
      !(map.size_m[1] > 0)) {
    return absl::InvalidArgumentError("--resolution and --map-size must be > 0");
  }
  if (map.origin_m.size() != 2) return absl::InvalidArgumentError("--map-origin takes x,y");
  // Checked in doubles before geometry() casts to int: a huge size must not overflow.
  const double cells =
      std::ceil(map.size_m[0] / map.resolution_m) * std::ceil(map.size_m[1] / map.resolution_m);
  if (!(cells <= static_cast<double>(std::int64_t{1} << 31))) {
    return absl::InvalidArgumentError(
        "--map-size / --resolution: more than 2^31 cells; use a coarser resolution");
  }
  if (listen.tls.cert.empty() != listen.tls.key.empty())
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together");
  if (listen.tls.cert.empty() && !listen.tls.client_ca.empty())
    return absl::InvalidArgumentError("--tls-client-ca needs --tls-cert");
  return absl::OkStatus();
}

bool ServerConfig::loopbackOnly() const {
  const auto& a = listen.address;
  return a.rfind("127.", 0) == 0 || a.rfind("localhost:", 0) == 0 || a.rfind("[::1]", 0) == 0;
}

namespace {

// Where it listens, which model, and the map: the site frame, grid, prior and data folder.
void addSiteOptions(CLI::App& app, ServerConfig& c) {
  app.add_option("--address", c.listen.address, "host:port to listen on (port 0 picks a free one)")
      ->capture_default_str();
  app.add_option("--model", c.models.model,
                 "model bundle directory (from `regolith train`), or a bundle name in --model-dir");
  app.add_option("--model-dir", c.models.library,
                 "model library: a directory of bundle directories, for ListModels / LoadModel");
  app.add_option("--catalogue", c.models.catalogue,
                 "terrain class catalogue YAML (default: rock 0.3, sand 2.0)");
  app.add_option("--inference-precision", c.models.inference_precision,
                 "bundle (each model's own), fp32, int16 (16-bit integer products, "
                 "probabilities within a few 1e-3 of fp32's) or bf16 (BF16 conv products, "
                 "AVX-512 BF16) for every model loaded")
      ->check(CLI::IsMember({"bundle", "fp32", "int16", "bf16"}))
      ->capture_default_str();
  app.add_option("--novelty-false-alarm", c.models.novelty_false_alarm,
                 "the share of validation windows every model's novelty threshold flags, from "
                 "the quantiles its bundle keeps (0: each bundle's own)")
      // 0, or a share LoadModel's novelty_false_alarm would accept too.
      ->check(CLI::Range(0.0, 0.0) |
              CLI::Range(classifier::NoveltyModel::kLowestFalseAlarmSetting,
                         classifier::NoveltyModel::kHighestFalseAlarmSetting))
      ->capture_default_str();
  app.add_option("--port-file", c.listen.port_file,
                 "write the bound port to this file once listening");
  app.add_option("--data-dir", c.map.data_dir,
                 "keep the map durable in DIR/map.sqlite (reloaded at start) and named snapshots "
                 "in DIR/snapshots; without it the map lives in memory");
  app.add_option("--frame-body", c.map.body_crs, "geographic CRS of the body for the site frame")
      ->capture_default_str();
  app.add_option("--frame-lat", c.map.origin_latitude_deg, "site origin latitude [deg]")
      ->capture_default_str();
  app.add_option("--frame-lon", c.map.origin_longitude_deg, "site origin longitude [deg]")
      ->capture_default_str();
  app.add_option("--map-origin", c.map.origin_m, "south-west corner x,y [m]")
      ->expected(2)
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--map-size", c.map.size_m, "map width,height [m]")
      ->expected(2)
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--resolution", c.map.resolution_m, "map cell size [m]")->capture_default_str();
  app.add_option("--prior-map", c.map.prior_map,
                 "GeoTIFF prior (probability/<class> bands or a cost band, in the map's CRS)");
  app.add_option("--prior-weight", c.map.prior_weight, "prior mass relative to the uniform prior")
      ->capture_default_str();
}

// Inference batching, planning budgets, shutdown, logs and the store cap.
void addServiceOptions(CLI::App& app, ServerConfig& c) {
  auto& service_options = c.service;
  app.add_option("--inference-threads", service_options.batcher.threads,
                 "threads classifying windows (each single-threaded)")
      ->check(CLI::Range(1, 64))
      ->capture_default_str();
  app.add_option("--max-batch-windows", service_options.batcher.max_batch_windows,
                 "windows per forward pass at most (windows of all streams share a pass)")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  app.add_option("--max-queued-windows", service_options.batcher.max_queued_windows,
                 "windows waiting for inference at most; streams beyond wait (never drop)")
      ->check(CLI::Range(1, 1 << 20))
      ->capture_default_str();
  app.add_option("--default-plan-seconds", service_options.default_plan_seconds,
                 "planning budget when a request leaves time_budget_s at 0 [s]")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--shutdown-grace", c.shutdown_grace_s,
                 "on SIGTERM, time streams get to finish before they are cancelled [s]")
      ->capture_default_str();
  app.add_option("--log-format", c.log.format, "text or json (one JSON object per line)")
      ->check(CLI::IsMember({"text", "json"}))
      ->capture_default_str();
  app.add_option("--log-level", c.log.level, "debug, info, warning or error")
      ->check(CLI::IsMember({"debug", "info", "warning", "error"}))
      ->capture_default_str();
  app.add_option("--max-store-mb", c.map.max_store_mb,
                 "cap on DIR/map.sqlite [MB] (0: none); when reached, streams end with "
                 "RESOURCE_EXHAUSTED and nothing already stored is touched")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
}

// Authentication, TLS and every per-request and per-stream limit (SECURITY.md#limits).
void addSecurityOptions(CLI::App& app, ServerConfig& c) {
  auto& service_options = c.service;
  app.add_option("--tokens", c.auth.tokens,
                 "YAML of hashed bearer tokens with roles (see server/include/.../Auth.h); "
                 "without it every client is trusted");
  app.add_option("--max-streams-per-token", c.auth.max_streams_per_token,
                 "concurrent telemetry streams per token unless its entry says (0: no limit)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--max-streams", service_options.max_streams,
                 "concurrent telemetry streams in all")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--max-message-bytes", c.listen.max_message_bytes,
                 "largest message a client may send (chunks, requests) [bytes]")
      ->check(CLI::Range(1024, 1 << 30))
      ->capture_default_str();
  app.add_option("--max-region-cells", service_options.max_region_cells,
                 "largest GetMap / ExportMap region [cells]")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--max-plan-seconds", service_options.max_plan_seconds,
                 "longest planning budget one request may ask for [s]")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--max-response-values", service_options.max_response_values,
                 "most layer values (layers x cells) one GetMap / GetMapTile response or "
                 "WatchMap message carries")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  auto& stream_limits = service_options.stream;
  app.add_option("--max-chunk-span-s", stream_limits.max_chunk_span_s,
                 "telemetry time one chunk may add to its stream [s]")
      ->check(CLI::Range(0.01, 3600.0))
      ->capture_default_str();
  app.add_option("--max-windows-per-chunk", stream_limits.max_windows_per_chunk,
                 "windows one telemetry chunk may complete")
      ->check(CLI::Range(1, 1 << 16))
      ->capture_default_str();
  app.add_option("--max-rover-id-bytes", stream_limits.max_rover_id_bytes,
                 "longest rover_id [bytes]")
      ->check(CLI::Range(1, 4096))
      ->capture_default_str();
  app.add_option("--max-pose-speed", stream_limits.max_pose_speed_m_s,
                 "fastest plausible motion between two poses [m/s]; faster jumps are refused")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--max-window-cells", stream_limits.max_window_cells,
                 "most map cells one window's footprint may cover")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--tls-cert", c.listen.tls.cert, "server certificate chain (PEM): serve TLS only");
  app.add_option("--tls-key", c.listen.tls.key, "the certificate's private key (PEM)");
  app.add_option("--tls-client-ca", c.listen.tls.client_ca,
                 "CA (PEM) whose client certificates are required (mutual TLS)");
}

}  // namespace

void addServerOptions(CLI::App& app, ServerConfig& c, bool& print_config) {
  app.config_formatter(std::make_shared<YamlConfig>());
  app.set_config("--config", "", "YAML configuration file (keys: the long option names)");
  // A typo in the file (`resolutoin:`) is an error naming the key, never silently a default.
  app.allow_config_extras(CLI::config_extras_mode::error);
  app.set_version_flag("--version", std::string("regolith-server ") + REGOLITH_VERSION);
  app.add_flag("--print-config", print_config,
               "print the configuration (file + flags + defaults) as YAML and exit")
      ->configurable(false);
  addSiteOptions(app, c);
  addServiceOptions(app, c);
  addSecurityOptions(app, c);
}

absl::StatusOr<ServerConfig> parseServerConfig(const std::vector<std::string>& arguments) {
  ServerConfig config;
  bool print_config = false;
  CLI::App app{"regolith-server"};
  addServerOptions(app, config, print_config);
  std::vector<std::string> reversed(arguments.rbegin(), arguments.rend() - 1);
  try {
    app.parse(reversed);  // CLI11 takes the arguments in reverse, without the program
  } catch (const CLI::ParseError& e) {
    return absl::InvalidArgumentError(e.what());
  }
  if (auto s = config.validate(); !s.ok()) return s;
  return config;
}

}  // namespace regolith::server
