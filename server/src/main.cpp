// regolith-server: serves regolith.v1.TerrainAdvisor for one model bundle and one terrain map.
#include <grpcpp/ext/proto_server_reflection_plugin.h>
#include <grpcpp/grpcpp.h>
#include <grpcpp/health_check_service_interface.h>

#include <CLI/CLI.hpp>
#include <atomic>
#include <chrono>
#include <csignal>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <thread>

#include "regolith/Version.h"
#include "regolith/mapping/ClassCatalogue.h"
#include "regolith/mapping/DurableMap.h"
#include "regolith/server/DataDirLock.h"
#include "regolith/server/TerrainAdvisorService.h"
#include "regolith/server/YamlConfig.h"

namespace {

std::atomic<bool> g_stop{false};
extern "C" void onSignal(int) { g_stop = true; }

bool isLoopback(const std::string& address) {
  return address.rfind("127.", 0) == 0 || address.rfind("localhost:", 0) == 0 ||
         address.rfind("[::1]", 0) == 0;
}

absl::StatusOr<std::string> readPem(const std::string& path, const char* flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(std::string(flag) + ": cannot read " + path);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// Plain gRPC without a certificate; TLS with one; mutual TLS when a client CA is given.
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> serverCredentials(
    const std::string& cert, const std::string& key, const std::string& client_ca) {
  if (cert.empty() != key.empty())
    return absl::InvalidArgumentError("--tls-cert and --tls-key go together");
  if (cert.empty()) {
    if (!client_ca.empty()) return absl::InvalidArgumentError("--tls-client-ca needs --tls-cert");
    return grpc::InsecureServerCredentials();
  }
  grpc::SslServerCredentialsOptions ssl(
      client_ca.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                        : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  auto c = readPem(cert, "--tls-cert");
  if (!c.ok()) return c.status();
  auto k = readPem(key, "--tls-key");
  if (!k.ok()) return k.status();
  ssl.pem_key_cert_pairs.push_back({*k, *c});
  if (!client_ca.empty()) {
    auto ca = readPem(client_ca, "--tls-client-ca");
    if (!ca.ok()) return ca.status();
    ssl.pem_root_certs = *ca;
  }
  return grpc::SslServerCredentials(ssl);
}

int fail(const absl::Status& s, const char* what) {
  std::cerr << "regolith-server: " << what << ": " << s << "\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Regolith terrain advisory server (regolith.v1.TerrainAdvisor)"};
  app.config_formatter(std::make_shared<regolith::server::YamlConfig>());
  app.set_config("--config", "", "YAML configuration file (keys: the long option names)");
  // A typo in the file (`resolutoin:`) is an error naming the key, never silently a default.
  app.allow_config_extras(CLI::config_extras_mode::error);
  app.set_version_flag("--version", std::string("regolith-server ") + REGOLITH_VERSION);
  bool print_config = false;
  app.add_flag("--print-config", print_config,
               "print the configuration (file + flags + defaults) as YAML and exit")
      ->configurable(false);
  std::string address = "127.0.0.1:50051", model = "", model_dir, catalogue_path, port_file;
  std::string body_crs = "IAU_2015:49900";
  double lat0 = 18.4447, lon0 = 77.4508;
  std::vector<double> origin = {-60, -60}, size = {120, 120};
  double resolution = 0.5;
  app.add_option("--address", address, "host:port to listen on (port 0 picks a free one)")
      ->capture_default_str();
  app.add_option("--model", model,
                 "model bundle directory (from `regolith train`), or a bundle name in --model-dir");
  app.add_option("--model-dir", model_dir,
                 "model library: a directory of bundle directories, for ListModels / LoadModel");
  app.add_option("--catalogue", catalogue_path,
                 "terrain class catalogue YAML (default: rock 0.3, sand 2.0)");
  app.add_option("--port-file", port_file, "write the bound port to this file once listening");
  std::string data_dir;
  app.add_option("--data-dir", data_dir,
                 "keep the map durable in DIR/map.sqlite (reloaded at start) and named snapshots "
                 "in DIR/snapshots; without it the map lives in memory");
  app.add_option("--frame-body", body_crs, "geographic CRS of the body for the site frame")
      ->capture_default_str();
  app.add_option("--frame-lat", lat0, "site origin latitude [deg]")->capture_default_str();
  app.add_option("--frame-lon", lon0, "site origin longitude [deg]")->capture_default_str();
  app.add_option("--map-origin", origin, "south-west corner x,y [m]")
      ->expected(2)
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--map-size", size, "map width,height [m]")
      ->expected(2)
      ->delimiter(',')
      ->capture_default_str();
  app.add_option("--resolution", resolution, "map cell size [m]")->capture_default_str();
  std::string prior_map;
  float prior_weight = 1.0f;
  app.add_option("--prior-map", prior_map,
                 "GeoTIFF prior (probability/<class> bands or a cost band, in the map's CRS)");
  app.add_option("--prior-weight", prior_weight, "prior mass relative to the uniform prior")
      ->capture_default_str();
  regolith::server::ServiceOptions service_options;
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
  double shutdown_grace_s = 5;
  app.add_option("--shutdown-grace", shutdown_grace_s,
                 "on SIGTERM, time streams get to finish before they are cancelled [s]")
      ->capture_default_str();
  std::string log_format = "text", log_level = "info";
  app.add_option("--log-format", log_format, "text or json (one JSON object per line)")
      ->check(CLI::IsMember({"text", "json"}))
      ->capture_default_str();
  app.add_option("--log-level", log_level, "debug, info, warning or error")
      ->check(CLI::IsMember({"debug", "info", "warning", "error"}))
      ->capture_default_str();
  double max_store_mb = 0;
  app.add_option("--max-store-mb", max_store_mb,
                 "cap on DIR/map.sqlite [MB] (0: none); when reached, streams end with "
                 "RESOURCE_EXHAUSTED and nothing already stored is touched")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  std::string tokens_path, tls_cert, tls_key, tls_client_ca;
  int max_streams_per_token = 16, max_message_bytes = 4 << 20;
  app.add_option("--tokens", tokens_path,
                 "YAML of hashed bearer tokens with roles (see server/include/.../Auth.h); "
                 "without it every client is trusted");
  app.add_option("--max-streams-per-token", max_streams_per_token,
                 "concurrent telemetry streams per token unless its entry says (0: no limit)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  app.add_option("--max-streams", service_options.max_streams,
                 "concurrent telemetry streams in all")
      ->check(CLI::PositiveNumber)
      ->capture_default_str();
  app.add_option("--max-message-bytes", max_message_bytes,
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
  app.add_option("--tls-cert", tls_cert, "server certificate chain (PEM): serve TLS only");
  app.add_option("--tls-key", tls_key, "the certificate's private key (PEM)");
  app.add_option("--tls-client-ca", tls_client_ca,
                 "CA (PEM) whose client certificates are required (mutual TLS)");
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Help and --version exit 0; every usage error exits 2, as the README documents.
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  if (print_config) {
    std::cout << app.config_to_str(true, true);
    return 0;
  }
  if (model.empty()) {
    return fail(absl::InvalidArgumentError("--model is required (a bundle directory or a name "
                                           "in --model-dir)"),
                "configuration");
  }
  regolith::server::LogLevel level = regolith::server::LogLevel::kInfo;
  regolith::server::parseLogLevel(log_level, &level);
  auto log = std::make_shared<regolith::server::EventLog>(std::cout, log_format == "json", level);

  auto catalogue = catalogue_path.empty()
                       ? absl::StatusOr<regolith::mapping::ClassCatalogue>(
                             regolith::mapping::ClassCatalogue::rockAndSand())
                       : regolith::mapping::ClassCatalogue::fromYaml(catalogue_path);
  if (!catalogue.ok()) return fail(catalogue.status(), "loading the class catalogue");
  auto models = std::make_shared<regolith::server::ModelRegistry>(model_dir, catalogue->names());
  {
    const bool by_name = !model_dir.empty() && model.find('/') == std::string::npos &&
                         std::filesystem::is_directory(std::filesystem::path(model_dir) / model);
    const absl::Status loaded =
        by_name ? models->activate(model).status() : models->activatePath(model);
    if (!loaded.ok()) return fail(loaded, "loading the model");
  }
  auto frame = regolith::mapping::GeoFrame::siteCentred("site", body_crs, lat0, lon0);
  if (!frame.ok()) return fail(frame.status(), "creating the map frame");
  if (resolution <= 0 || size[0] <= 0 || size[1] <= 0) {
    return fail(absl::InvalidArgumentError("--resolution and --map-size must be > 0"),
                "map geometry");
  }
  regolith::mapping::GridGeometry geometry;
  geometry.origin_m = {origin[0], origin[1]};
  geometry.resolution_m = resolution;
  geometry.columns = static_cast<int>(std::ceil(size[0] / resolution));
  geometry.rows = static_cast<int>(std::ceil(size[1] / resolution));
  auto map = std::make_shared<regolith::mapping::TerrainMap>(geometry, std::move(*frame),
                                                             std::move(*catalogue));
  regolith::mapping::DurableMapOptions map_options;
  map_options.prior_path = prior_map;
  map_options.prior_weight = prior_weight;
  std::shared_ptr<regolith::mapping::SnapshotLibrary> snapshots;
  std::unique_ptr<regolith::server::DataDirLock> data_dir_lock;
  if (!data_dir.empty()) {
    std::error_code ec;
    std::filesystem::create_directories(data_dir, ec);
    // Before anything in the folder is touched: a second server fails here, naming the first.
    auto locked = regolith::server::DataDirLock::acquire(data_dir);
    if (!locked.ok()) return fail(locked.status(), "locking the data folder");
    data_dir_lock = std::move(*locked);
    snapshots = std::make_shared<regolith::mapping::SnapshotLibrary>(
        (std::filesystem::path(data_dir) / "snapshots").string());
    map_options.store_path = (std::filesystem::path(data_dir) / "map.sqlite").string();
    map_options.max_store_bytes = static_cast<std::uint64_t>(max_store_mb * 1024 * 1024);
  }
  regolith::mapping::DurableMapReport opened_map;
  auto durable = regolith::mapping::DurableMap::open(map, map_options, &opened_map);
  if (!durable.ok()) return fail(durable.status(), "opening the map (prior, store, replay)");
  if (!prior_map.empty())
    log->info("prior_map_loaded", {{"file", prior_map}, {"cells", opened_map.prior_cells}});
  if (!data_dir.empty()) {
    log->info("map_reloaded", {{"data_dir", data_dir},
                               {"observations", opened_map.replayed},
                               {"seconds", opened_map.replay_seconds},
                               {"map_version", map->snapshot()->version()}});
  }
  if (!tokens_path.empty()) {
    auto auth = regolith::server::Authenticator::fromYaml(tokens_path, max_streams_per_token);
    if (!auth.ok()) return fail(auth.status(), "loading the tokens");
    log->info("tokens_loaded", {{"file", tokens_path}, {"tokens", (*auth)->size()}});
    service_options.auth = std::move(*auth);
  }
  auto credentials = serverCredentials(tls_cert, tls_key, tls_client_ca);
  if (!credentials.ok()) return fail(credentials.status(), "TLS");
  auto service = regolith::server::TerrainAdvisorService::create(models, std::move(*durable),
                                                                 snapshots, service_options, log);
  if (!service.ok()) return fail(service.status(), "starting the service");

  if (!isLoopback(address) && (tls_cert.empty() || tokens_path.empty())) {
    const std::string missing = tls_cert.empty() && tokens_path.empty() ? "TLS or authentication"
                                : tls_cert.empty()                      ? "TLS"
                                                                        : "authentication";
    std::cerr << "regolith-server: WARNING: listening on " << address << " without " << missing
              << ": anyone who can reach it can "
              << (tokens_path.empty() ? "stream, read the map and reset it"
                                      : "read the tokens and telemetry on the wire")
              << "\n";
    log->warning("insecure_listener", {{"address", address}, {"missing", missing}});
  }
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(address, *credentials, &port);
  builder.SetMaxReceiveMessageSize(max_message_bytes);
  // gRPC sets SO_REUSEPORT by default: a second server on the same port would then "listen"
  // too and the kernel would split clients (and the map) between the two. One server per port.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.RegisterService(service->get());
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::cerr << "regolith-server: cannot listen on " << address << "\n";
    return 3;
  }
  // Health by service name too, as gRPC health clients ask for it (an empty name is the server).
  server->GetHealthCheckService()->SetServingStatus(
      regolith::v1::TerrainAdvisor::service_full_name(), true);
  const auto active = models->active();
  // Scripts wait for this line; keep its wording. With --log-format json stdout is JSON Lines
  // only, so the line goes to stderr (the `listening` event carries the port).
  (log_format == "json" ? std::cerr : std::cout) << "regolith-server: listening on port " << port
                                                 << " (model " << active->name << ")" << std::endl;
  log->info("listening", {{"port", port},
                          {"model", active->name},
                          {"model_id", active->bundle->info().model_id},
                          {"inference_threads", service_options.batcher.threads},
                          {"max_queued_windows", service_options.batcher.max_queued_windows}});
  if (!port_file.empty()) {
    const std::string tmp = port_file + ".tmp";
    std::ofstream(tmp) << port << "\n";
    std::rename(tmp.c_str(), port_file.c_str());  // readers never see a half-written file
  }
  std::signal(SIGTERM, onSignal);
  std::signal(SIGINT, onSignal);
  std::thread stopper([&] {
    while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    log->info("shutting_down", {{"grace_s", shutdown_grace_s}});
    (*service)->beginShutdown();
    server->Shutdown(std::chrono::system_clock::now() +
                     std::chrono::milliseconds(static_cast<int>(shutdown_grace_s * 1000)));
  });
  server->Wait();
  g_stop = true;
  stopper.join();
  const auto m = (*service)->metrics().snapshot();
  service->reset();  // finishes queued windows into the map and store
  log->info("stopped", {{"streams", m.streams_total}, {"windows", m.windows_total}});
  return 0;
}
