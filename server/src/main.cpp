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

#include "regolith/mapping/ClassCatalogue.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/MapStore.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace {

std::atomic<bool> g_stop{false};
extern "C" void onSignal(int) { g_stop = true; }

bool isLoopback(const std::string& address) {
  return address.rfind("127.", 0) == 0 || address.rfind("localhost:", 0) == 0 ||
         address.rfind("[::1]", 0) == 0;
}

int fail(const absl::Status& s, const char* what) {
  std::cerr << "regolith-server: " << what << ": " << s << "\n";
  return 2;
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Regolith terrain advisory server (regolith.v1.TerrainAdvisor)"};
  std::string address = "127.0.0.1:50051", model_dir, catalogue_path, port_file;
  std::string body_crs = "IAU_2015:49900";
  double lat0 = 18.4447, lon0 = 77.4508;
  std::vector<double> origin = {-60, -60}, size = {120, 120};
  double resolution = 0.5;
  app.add_option("--address", address, "host:port to listen on (port 0 picks a free one)")
      ->capture_default_str();
  app.add_option("--model", model_dir, "model bundle directory (from `regolith train`)")
      ->required();
  app.add_option("--catalogue", catalogue_path,
                 "terrain class catalogue YAML (default: rock 0.3, sand 2.0)");
  app.add_option("--port-file", port_file, "write the bound port to this file once listening");
  std::string data_dir;
  app.add_option("--data-dir", data_dir,
                 "keep the map durable in DIR/map.sqlite (reloaded at start); without it the map "
                 "lives in memory");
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
  CLI11_PARSE(app, argc, argv);

  auto bundle = regolith::classifier::ModelBundle::load(model_dir);
  if (!bundle.ok()) return fail(bundle.status(), "loading the model");
  auto catalogue = catalogue_path.empty()
                       ? absl::StatusOr<regolith::mapping::ClassCatalogue>(
                             regolith::mapping::ClassCatalogue::rockAndSand())
                       : regolith::mapping::ClassCatalogue::fromYaml(catalogue_path);
  if (!catalogue.ok()) return fail(catalogue.status(), "loading the class catalogue");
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
  if (!prior_map.empty()) {
    // Before replay: stored estimates refine the prior exactly as they did live.
    auto cells = regolith::mapping::importPriorGeoTiff(*map, prior_map, prior_weight);
    if (!cells.ok()) return fail(cells.status(), "importing the prior map");
    std::cout << "regolith-server: prior map " << prior_map << " on " << *cells << " cells"
              << std::endl;
  }
  std::shared_ptr<regolith::mapping::MapStore> store;
  std::shared_ptr<regolith::mapping::SnapshotLibrary> snapshots;
  if (!data_dir.empty()) {
    snapshots = std::make_shared<regolith::mapping::SnapshotLibrary>(
        (std::filesystem::path(data_dir) / "snapshots").string());
    std::error_code ec;
    std::filesystem::create_directories(data_dir, ec);
    auto opened = regolith::mapping::MapStore::open(
        (std::filesystem::path(data_dir) / "map.sqlite").string());
    if (!opened.ok()) return fail(opened.status(), "opening the map store");
    store = std::move(*opened);
    const auto t0 = std::chrono::steady_clock::now();
    auto replayed = store->replay(*map);
    if (!replayed.ok()) return fail(replayed.status(), "reloading the map");
    std::cout << "regolith-server: reloaded " << *replayed << " observations from " << data_dir
              << " in "
              << std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count()
              << " s (map version " << map->snapshot()->version() << ")" << std::endl;
  }
  auto service = regolith::server::TerrainAdvisorService::create(
      std::make_shared<const regolith::classifier::ModelBundle>(std::move(*bundle)), map, store,
      snapshots);
  if (!service.ok()) return fail(service.status(), "starting the service");

  if (!isLoopback(address)) {
    std::cerr
        << "regolith-server: WARNING: listening on " << address
        << " without TLS or authentication: anyone who can reach it can stream and read the map\n";
  }
  grpc::EnableDefaultHealthCheckService(true);
  grpc::reflection::InitProtoReflectionServerBuilderPlugin();
  grpc::ServerBuilder builder;
  int port = 0;
  builder.AddListeningPort(address, grpc::InsecureServerCredentials(), &port);
  builder.RegisterService(service->get());
  std::unique_ptr<grpc::Server> server = builder.BuildAndStart();
  if (!server || port == 0) {
    std::cerr << "regolith-server: cannot listen on " << address << "\n";
    return 3;
  }
  std::cout << "regolith-server: listening on port " << port << " (model " << model_dir << ")"
            << std::endl;
  if (!port_file.empty()) {
    const std::string tmp = port_file + ".tmp";
    std::ofstream(tmp) << port << "\n";
    std::rename(tmp.c_str(), port_file.c_str());  // readers never see a half-written file
  }
  std::signal(SIGTERM, onSignal);
  std::signal(SIGINT, onSignal);
  std::thread stopper([&] {
    while (!g_stop) std::this_thread::sleep_for(std::chrono::milliseconds(100));
    std::cout << "regolith-server: shutting down" << std::endl;
    server->Shutdown(std::chrono::system_clock::now() + std::chrono::seconds(5));
  });
  server->Wait();
  g_stop = true;
  stopper.join();
  return 0;
}
