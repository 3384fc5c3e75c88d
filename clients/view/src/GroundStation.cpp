#include "regolith/view/GroundStation.h"

#include <httplib.h>

#include <atomic>
#include <filesystem>
#include <fstream>
#include <list>
#include <map>
#include <mutex>
#include <nlohmann/json.hpp>
#include <thread>

#include "JsonBridge.h"
#include "LiveFeed.h"
#include "absl/strings/ascii.h"
#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_replace.h"
#include "regolith/clients/ReportPage.h"
#include "regolith/mapping/GeoFrame.h"

namespace regolith::view {
namespace fs = std::filesystem;

std::string defaultWebDir() { return clients::webAssetsDir(); }

struct GroundStation::Impl {
  GroundStationOptions options;
  std::unique_ptr<httplib::Server> http;
  std::thread serving;
  int port = 0;
  std::atomic<int> live_feeds{0};
  // Clients by bearer token, so that each browser's calls carry its own; bounded.
  std::mutex clients_mutex;
  std::map<std::string, std::shared_ptr<clients::RegolithClient>> clients;
  std::mutex frame_mutex;
  std::optional<mapping::GeoFrame> frame;  // from the server's MapInfo, on first /api/geo

  std::shared_ptr<clients::RegolithClient> clientFor(const httplib::Request& request);
  void routes();
  void live(const httplib::Request& request, httplib::Response& response);
  void exportFile(const httplib::Request& request, httplib::Response& response);
  void geo(const httplib::Request& request, httplib::Response& response);
  void savedMap(const httplib::Request& request, httplib::Response& response);
};

namespace {

constexpr std::size_t kMaxCachedClients = 64;

void sendJson(httplib::Response& response, const std::string& body) {
  response.set_header("Cache-Control", "no-store");
  response.set_content(body, "application/json");
}

void sendError(httplib::Response& response, const absl::Status& status) {
  response.status = httpStatusOf(status.code());
  sendJson(response, errorJson(status));
}

// A unary RPC's answer as JSON, or its error with the matching HTTP status.
template <class Message>
void answer(httplib::Response& response, const absl::StatusOr<Message>& result) {
  if (!result.ok()) return sendError(response, result.status());
  sendJson(response, toJson(*result));
}

absl::StatusOr<double> numberParam(const httplib::Request& request, const std::string& name) {
  if (!request.has_param(name.c_str()))
    return absl::InvalidArgumentError(absl::StrCat(name, ": missing"));
  const std::string text = request.get_param_value(name.c_str());
  try {
    std::size_t used = 0;
    const double value = std::stod(text, &used);
    if (used == text.size() && std::isfinite(value)) return value;
  } catch (const std::exception&) {
  }
  return absl::InvalidArgumentError(absl::StrCat(name, ": '", text, "' is not a finite number"));
}

}  // namespace

std::shared_ptr<clients::RegolithClient> GroundStation::Impl::clientFor(
    const httplib::Request& request) {
  std::string token;
  const std::string authorization = request.get_header_value("Authorization");
  if (absl::StartsWithIgnoreCase(authorization, "Bearer ")) token = authorization.substr(7);
  std::lock_guard lock(clients_mutex);
  // A browser trying many tokens: start afresh rather than grow.
  if (clients.size() >= kMaxCachedClients && !clients.count(token)) clients.clear();
  auto& client = clients[token];
  if (!client) {
    ConnectionOptions connection = options.connection;
    connection.token = token;
    client = std::make_shared<clients::RegolithClient>(options.server, connection);
  }
  return client;
}

void GroundStation::Impl::live(const httplib::Request& request, httplib::Response& response) {
  auto client = clientFor(request);
  // Refused before the stream starts, so that the page sees 401 / 403 as a status.
  if (auto probe = client->metrics(5); !probe.ok()) return sendError(response, probe.status());
  if (live_feeds.fetch_add(1) >= options.max_live_feeds) {
    --live_feeds;
    return sendError(response, absl::UnavailableError(
                                   absl::StrCat("this ground station already serves its limit of ",
                                                options.max_live_feeds, " live views")));
  }
  auto feed = std::make_shared<LiveFeed>(client, options.watch_interval_ms);
  response.set_header("Cache-Control", "no-store");
  response.set_chunked_content_provider(
      "application/x-ndjson",
      [feed](std::size_t, httplib::DataSink& sink) {
        const auto line = feed->next(std::chrono::seconds(1));
        if (!line) {
          sink.done();
          return true;
        }
        const std::string out = *line + "\n";  // "" is the heartbeat that finds a closed tab
        return sink.write(out.data(), out.size());
      },
      [this, feed](bool) {
        feed->stop();
        --live_feeds;
      });
}

void GroundStation::Impl::exportFile(const httplib::Request& request, httplib::Response& response) {
  const std::string format = request.get_param_value("format");
  v1::ExportFormat proto_format = v1::EXPORT_FORMAT_UNSPECIFIED;
  const std::string enum_name =
      "EXPORT_FORMAT_" + absl::AsciiStrToUpper(absl::StrReplaceAll(format, {{"-", "_"}}));
  if (format.empty() || !v1::ExportFormat_Parse(enum_name, &proto_format) ||
      proto_format == v1::EXPORT_FORMAT_UNSPECIFIED) {
    return sendError(response, absl::InvalidArgumentError(absl::StrCat(
                                   "format: '", format,
                                   "' is not one of geotiff, cog, png, png-cost, png-entropy, "
                                   "octomap, octomap-cost, terrain-octree")));
  }
  v1::ExportMapRequest export_request;
  export_request.set_format(proto_format);
  export_request.set_snapshot(request.get_param_value("snapshot"));
  const fs::path dir = fs::temp_directory_path() / "regolith-view";
  std::error_code ec;
  fs::create_directories(dir, ec);
  static std::atomic<std::uint64_t> serial{0};
  const fs::path file = dir / absl::StrCat(::getpid(), "-", serial++, ".part");
  auto size = clientFor(request)->exportMap(export_request, file.string());
  if (!size.ok()) {
    fs::remove(file, ec);
    return sendError(response, size.status());
  }
  std::ifstream in(file, std::ios::binary);
  std::string bytes((std::istreambuf_iterator<char>(in)), std::istreambuf_iterator<char>());
  fs::remove(file, ec);
  const bool png = absl::StartsWith(format, "png");
  const bool tiff = format == "geotiff" || format == "cog";
  const std::string name = absl::StrCat("regolith-map-", format,
                                        png    ? ".png"
                                        : tiff ? ".tif"
                                               : ".ot");
  response.set_header("Content-Disposition", absl::StrCat("attachment; filename=\"", name, "\""));
  response.set_content(std::move(bytes), png    ? "image/png"
                                         : tiff ? "image/tiff"
                                                : "application/octet-stream");
}

void GroundStation::Impl::geo(const httplib::Request& request, httplib::Response& response) {
  const auto x = numberParam(request, "x"), y = numberParam(request, "y");
  if (!x.ok()) return sendError(response, x.status());
  if (!y.ok()) return sendError(response, y.status());
  std::optional<mapping::GeoFrame> frame;
  {
    std::lock_guard lock(frame_mutex);
    frame = this->frame;
  }
  if (!frame) {
    auto info = clientFor(request)->info();
    if (!info.ok()) return sendError(response, info.status());
    auto made = mapping::GeoFrame::fromCrs(info->map().frame_name(), info->map().crs_wkt());
    if (!made.ok()) return sendError(response, made.status());
    std::lock_guard lock(frame_mutex);
    this->frame = frame = *made;
  }
  auto g = frame->toGeographic({*x, *y});
  if (!g.ok()) return sendError(response, g.status());
  sendJson(response, nlohmann::json{{"latitude_deg", g->latitude_deg},
                                    {"longitude_deg", g->longitude_deg},
                                    {"crs", frame->geographicCrs()}}
                         .dump());
}

// A saved snapshot's whole map in the live feed's shape: one tile covering the grid.
void GroundStation::Impl::savedMap(const httplib::Request& request, httplib::Response& response) {
  v1::GetMapRequest get;
  get.set_snapshot(request.get_param_value("snapshot"));
  if (get.snapshot().empty()) {
    return sendError(response, absl::InvalidArgumentError("snapshot: a saved snapshot's name"));
  }
  for (auto layer : LiveFeed::kLayers) get.add_layers(layer);
  auto map = clientFor(request)->getMap(get, 60);
  if (!map.ok()) return sendError(response, map.status());
  v1::MapUpdate update;
  update.set_map_version(map->map_version());
  update.set_initial(true);
  auto* tile = update.add_tiles();
  *tile->mutable_geometry() = map->geometry();
  for (auto& layer : *map->mutable_layers()) *tile->add_layers() = std::move(layer);
  sendJson(response, mapUpdateJson(update));
}

void GroundStation::Impl::routes() {
  auto& s = *http;
  s.Get("/api/info", [this](const auto& req, auto& res) { answer(res, clientFor(req)->info()); });
  s.Get("/api/metrics",
        [this](const auto& req, auto& res) { answer(res, clientFor(req)->metrics()); });
  s.Get("/api/snapshots",
        [this](const auto& req, auto& res) { answer(res, clientFor(req)->listSnapshots()); });
  s.Post("/api/snapshots", [this](const auto& req, auto& res) {
    v1::SaveSnapshotRequest save;
    if (auto st = fromJson(req.body, &save); !st.ok()) return sendError(res, st);
    answer(res, clientFor(req)->saveSnapshot(save.name(), save.overwrite()));
  });
  s.Post("/api/routes", [this](const auto& req, auto& res) {
    v1::PlanRoutesRequest plan;
    if (auto st = fromJson(req.body, &plan); !st.ok()) return sendError(res, st);
    answer(res, clientFor(req)->planRoutes(plan));
  });
  s.Get("/api/live", [this](const auto& req, auto& res) { live(req, res); });
  s.Get("/api/export", [this](const auto& req, auto& res) { exportFile(req, res); });
  s.Get("/api/geo", [this](const auto& req, auto& res) { geo(req, res); });
  s.Get("/api/map", [this](const auto& req, auto& res) { savedMap(req, res); });
}

GroundStation::GroundStation(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}

GroundStation::~GroundStation() {
  stop();
  if (impl_->serving.joinable()) impl_->serving.join();
}

absl::StatusOr<std::unique_ptr<GroundStation>> GroundStation::start(GroundStationOptions options) {
  if (options.web_dir.empty()) options.web_dir = defaultWebDir();
  if (!fs::exists(fs::path(options.web_dir) / "index.html") ||
      !fs::exists(fs::path(options.web_dir) / "app.js")) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--web-dir: ", options.web_dir,
        " holds no built page (index.html, app.js); build it with scripts/setup.sh and make"));
  }
  if (options.tls_cert_file.empty() != options.tls_key_file.empty()) {
    return absl::InvalidArgumentError("--http-tls-cert and --http-tls-key go together");
  }
  auto impl = std::make_unique<Impl>();
  impl->options = options;
  if (!options.tls_cert_file.empty()) {
    impl->http = std::make_unique<httplib::SSLServer>(options.tls_cert_file.c_str(),
                                                      options.tls_key_file.c_str());
  } else {
    impl->http = std::make_unique<httplib::Server>();
  }
  if (!impl->http->is_valid()) {
    return absl::InvalidArgumentError(
        absl::StrCat("--http-tls-cert / --http-tls-key: ", options.tls_cert_file, " and ",
                     options.tls_key_file, " do not load"));
  }
  // Each live view holds one thread for as long as it is open: room for all, plus calls.
  const int threads = options.max_live_feeds + 8;
  impl->http->new_task_queue = [threads] { return new httplib::ThreadPool(threads); };
  impl->http->set_payload_max_length(1 << 20);
  impl->http->set_mount_point("/", options.web_dir);
  impl->routes();
  impl->port = options.listen_port == 0
                   ? impl->http->bind_to_any_port(options.listen_host)
                   : (impl->http->bind_to_port(options.listen_host, options.listen_port)
                          ? options.listen_port
                          : -1);
  if (impl->port <= 0) {
    return absl::UnavailableError(
        absl::StrCat("--listen: cannot bind ", options.listen_host, ":", options.listen_port));
  }
  Impl* raw = impl.get();
  impl->serving = std::thread([raw] { raw->http->listen_after_bind(); });
  return std::unique_ptr<GroundStation>(new GroundStation(std::move(impl)));
}

int GroundStation::port() const { return impl_->port; }

std::string GroundStation::url() const {
  return absl::StrCat(impl_->options.tls_cert_file.empty() ? "http" : "https", "://",
                      impl_->options.listen_host, ":", impl_->port, "/");
}

void GroundStation::wait() {
  if (impl_->serving.joinable()) impl_->serving.join();
}

void GroundStation::stop() { impl_->http->stop(); }

}  // namespace regolith::view
