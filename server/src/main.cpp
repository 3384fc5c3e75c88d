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
#include "regolith/classifier/TerrainClassifier.h"
#include "regolith/mapping/ClassCatalogue.h"
#include "regolith/mapping/DurableMap.h"
#include "regolith/server/DataDirLock.h"
#include "regolith/server/ServerConfig.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace {

std::atomic<bool> g_stop{false};
extern "C" void onSignal(int) { g_stop = true; }

absl::StatusOr<std::string> readPem(const std::string& path, const char* flag) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(std::string(flag) + ": cannot read " + path);
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

// Plain gRPC without a certificate; TLS with one; mutual TLS when a client CA is given.
// (ServerConfig::validate has checked that the files come in the right combination.)
absl::StatusOr<std::shared_ptr<grpc::ServerCredentials>> serverCredentials(
    const regolith::server::TlsConfig& tls) {
  if (tls.cert.empty()) return grpc::InsecureServerCredentials();
  grpc::SslServerCredentialsOptions ssl(
      tls.client_ca.empty() ? GRPC_SSL_DONT_REQUEST_CLIENT_CERTIFICATE
                            : GRPC_SSL_REQUEST_AND_REQUIRE_CLIENT_CERTIFICATE_AND_VERIFY);
  auto c = readPem(tls.cert, "--tls-cert");
  if (!c.ok()) return c.status();
  auto k = readPem(tls.key, "--tls-key");
  if (!k.ok()) return k.status();
  ssl.pem_key_cert_pairs.push_back({*k, *c});
  if (!tls.client_ca.empty()) {
    auto ca = readPem(tls.client_ca, "--tls-client-ca");
    if (!ca.ok()) return ca.status();
    ssl.pem_root_certs = *ca;
  }
  return grpc::SslServerCredentials(ssl);
}

int fail(const absl::Status& s, const char* what) {
  std::cerr << "regolith-server: " << what << ": " << s << "\n";
  return 2;
}

using regolith::server::EventLog;
using regolith::server::ServerConfig;

absl::StatusOr<std::shared_ptr<regolith::server::ModelRegistry>> openModels(
    const regolith::server::ModelConfig& c, const std::vector<std::string>& classes) {
  auto models = std::make_shared<regolith::server::ModelRegistry>(
      c.library, classes, c.inference_precision, c.novelty_false_alarm);
  const bool by_name = !c.library.empty() && c.model.find('/') == std::string::npos &&
                       std::filesystem::is_directory(std::filesystem::path(c.library) / c.model);
  const absl::Status loaded =
      by_name ? models->activate(c.model).status() : models->activatePath(c.model);
  if (!loaded.ok()) return loaded;
  return models;
}

// The map, its store and snapshots (with --data-dir), the prior and the replay.
struct OpenedMap {
  std::shared_ptr<regolith::mapping::DurableMap> durable;
  std::shared_ptr<regolith::mapping::SnapshotLibrary> snapshots;
  std::unique_ptr<regolith::server::DataDirLock> lock;
};

absl::StatusOr<OpenedMap> openMap(const regolith::server::MapConfig& c,
                                  regolith::mapping::ClassCatalogue catalogue, EventLog& log) {
  auto frame = regolith::mapping::GeoFrame::siteCentred("site", c.body_crs, c.origin_latitude_deg,
                                                        c.origin_longitude_deg);
  if (!frame.ok()) return frame.status();
  auto map = std::make_shared<regolith::mapping::TerrainMap>(c.geometry(), std::move(*frame),
                                                             std::move(catalogue));
  regolith::mapping::DurableMapOptions options;
  options.prior_path = c.prior_map;
  options.prior_weight = c.prior_weight;
  OpenedMap opened;
  if (!c.data_dir.empty()) {
    const std::filesystem::path dir(c.data_dir);
    std::error_code ec;
    std::filesystem::create_directories(dir, ec);
    // Before anything in the folder is touched: a second server fails here, naming the first.
    auto locked = regolith::server::DataDirLock::acquire(c.data_dir);
    if (!locked.ok()) return locked.status();
    opened.lock = std::move(*locked);
    opened.snapshots =
        std::make_shared<regolith::mapping::SnapshotLibrary>((dir / "snapshots").string());
    options.store_path = (dir / "map.sqlite").string();
    options.max_store_bytes = static_cast<std::uint64_t>(c.max_store_mb * 1024 * 1024);
  }
  regolith::mapping::DurableMapReport report;
  auto durable = regolith::mapping::DurableMap::open(map, options, &report);
  if (!durable.ok()) return durable.status();
  opened.durable = std::move(*durable);
  if (!c.prior_map.empty())
    log.info("prior_map_loaded", {{"file", c.prior_map}, {"cells", report.prior_cells}});
  if (!c.data_dir.empty()) {
    log.info("map_reloaded", {{"data_dir", c.data_dir},
                              {"observations", report.replayed},
                              {"seconds", report.replay_seconds},
                              {"map_version", map->snapshot()->version()}});
  }
  return opened;
}

void warnIfExposed(const ServerConfig& c, EventLog& log) {
  const bool tls = !c.listen.tls.cert.empty(), auth = !c.auth.tokens.empty();
  if (c.loopbackOnly() || (tls && auth)) return;
  const std::string missing = !tls && !auth ? "TLS or authentication"
                              : !tls        ? "TLS"
                                            : "authentication";
  std::cerr << "regolith-server: WARNING: listening on " << c.listen.address << " without "
            << missing << ": anyone who can reach it can "
            << (!auth ? "stream, read the map and reset it"
                      : "read the tokens and telemetry on the wire")
            << "\n";
  log.warning("insecure_listener", {{"address", c.listen.address}, {"missing", missing}});
}

// Builds the gRPC server on the configured address (health and reflection on), announces the
// port (stdout line, `listening` event, --port-file) and returns it; null when it cannot bind.
std::unique_ptr<grpc::Server> listen(const ServerConfig& config,
                                     const std::shared_ptr<grpc::ServerCredentials>& credentials,
                                     regolith::server::TerrainAdvisorService& service,
                                     const regolith::server::ModelRegistry& models, EventLog& log) {
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(config.listen.address, credentials, &port);
  builder.SetMaxReceiveMessageSize(config.listen.max_message_bytes);
  // gRPC sets SO_REUSEPORT by default: a second server on the same port would then "listen"
  // too and the kernel would split clients (and the map) between the two. One server per port.
  builder.AddChannelArgument(GRPC_ARG_ALLOW_REUSEPORT, 0);
  builder.RegisterService(&service);
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) return nullptr;
  // Health by service name too, as gRPC health clients ask for it (an empty name is the server).
  server->GetHealthCheckService()->SetServingStatus(
      regolith::v1::TerrainAdvisor::service_full_name(), true);
  const auto active = models.active();
  // Scripts wait for this line; keep its wording. With --log-format json stdout is JSON Lines
  // only, so the line goes to stderr (the `listening` event carries the port).
  (config.log.format == "json" ? std::cerr : std::cout)
      << "regolith-server: listening on port " << port << " (model " << active->name << ")"
      << std::endl;
  log.info("listening", {{"port", port},
                         {"model", active->name},
                         {"model_id", active->bundle->info().model_id},
                         {"inference_precision", active->bundle->classifier().inferencePrecision()},
                         {"inference_threads", config.service.batcher.threads},
                         {"max_queued_windows", config.service.batcher.max_queued_windows}});
  if (const auto& port_file = config.listen.port_file; !port_file.empty()) {
    const std::string tmp = port_file + ".tmp";
    std::ofstream(tmp) << port << "\n";
    std::rename(tmp.c_str(), port_file.c_str());  // readers never see a half-written file
  }
  return server;
}

}  // namespace

int main(int argc, char** argv) {
  ServerConfig config;
  bool print_config = false;
  CLI::App app{"Regolith terrain advisory server (regolith.v1.TerrainAdvisor)"};
  regolith::server::addServerOptions(app, config, print_config);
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
  if (auto s = config.validate(); !s.ok()) return fail(s, "configuration");
  regolith::server::LogLevel level = regolith::server::LogLevel::kInfo;
  regolith::server::parseLogLevel(config.log.level, &level);
  auto log = std::make_shared<EventLog>(std::cout, config.log.format == "json", level);

  auto catalogue = config.models.catalogue.empty()
                       ? absl::StatusOr<regolith::mapping::ClassCatalogue>(
                             regolith::mapping::ClassCatalogue::rockAndSand())
                       : regolith::mapping::ClassCatalogue::fromYaml(config.models.catalogue);
  if (!catalogue.ok()) return fail(catalogue.status(), "loading the class catalogue");
  // Each inference thread classifies its batch alone (--inference-threads sets how many run):
  // LibTorch's and the BLAS's own pools would only add threads that spin between calls (an
  // OpenBLAS worker took a fifth of the server's CPU at 800 rovers, yielding in a loop).
  regolith::classifier::setLibTorchThreads(1);
  auto models = openModels(config.models, catalogue->names());
  if (!models.ok()) return fail(models.status(), "loading the model");
  auto map = openMap(config.map, std::move(*catalogue), *log);
  if (!map.ok()) return fail(map.status(), "opening the map (prior, store, replay)");
  auto service_options = config.service;
  if (!config.auth.tokens.empty()) {
    auto auth = regolith::server::Authenticator::fromYaml(config.auth.tokens,
                                                          config.auth.max_streams_per_token);
    if (!auth.ok()) return fail(auth.status(), "loading the tokens");
    log->info("tokens_loaded", {{"file", config.auth.tokens}, {"tokens", (*auth)->size()}});
    service_options.auth = std::move(*auth);
  }
  auto credentials = serverCredentials(config.listen.tls);
  if (!credentials.ok()) return fail(credentials.status(), "TLS");
  auto service = regolith::server::TerrainAdvisorService::create(
      *models, map->durable, map->snapshots, service_options, log);
  if (!service.ok()) return fail(service.status(), "starting the service");
  warnIfExposed(config, *log);

  std::unique_ptr<grpc::Server> server = listen(config, *credentials, **service, **models, *log);
  if (!server) {
    std::cerr << "regolith-server: cannot listen on " << config.listen.address << "\n";
    return 3;
  }
  std::signal(SIGTERM, onSignal);
  std::signal(SIGINT, onSignal);
  std::thread stopper([&] {
    while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    log->info("shutting_down", {{"grace_s", config.shutdown_grace_s}});
    (*service)->beginShutdown();
    server->Shutdown(std::chrono::system_clock::now() +
                     std::chrono::milliseconds(static_cast<int>(config.shutdown_grace_s * 1000)));
  });
  server->Wait();
  g_stop = true;
  stopper.join();
  const auto m = (*service)->metrics().snapshot();
  service->reset();  // finishes queued windows into the map and store
  log->info("stopped", {{"streams", m.streams_total}, {"windows", m.windows_total}});
  return 0;
}
