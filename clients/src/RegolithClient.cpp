#include "regolith/clients/RegolithClient.h"

#include <grpcpp/health_check_service_interface.h>

#include <algorithm>
#include <chrono>
#include <fstream>
#include <map>
#include <thread>

#include "absl/strings/str_cat.h"
#include "regolith/mapping/Grid.h"

namespace regolith::clients {
std::chrono::system_clock::time_point deadlineIn(double seconds) {
  return std::chrono::system_clock::now() +
         std::chrono::microseconds(static_cast<std::int64_t>(seconds * 1e6));
}

absl::Status fromGrpc(const grpc::Status& status) {
  if (status.ok()) return absl::OkStatus();
  return absl::Status(static_cast<absl::StatusCode>(status.error_code()), status.error_message());
}

namespace {

absl::StatusOr<std::string> readFile(const std::string& path, const char* what) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(what, ": cannot read ", path));
  return std::string((std::istreambuf_iterator<char>(in)), {});
}

}  // namespace

absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> channelCredentials(
    const ConnectionOptions& o) {
  if (o.tls_ca_file.empty()) {
    if (!o.tls_cert_file.empty() || !o.tls_key_file.empty()) {
      return absl::InvalidArgumentError("--tls-cert/--tls-key need --tls-ca (the server's CA)");
    }
    return grpc::InsecureChannelCredentials();
  }
  grpc::SslCredentialsOptions ssl;
  auto ca = readFile(o.tls_ca_file, "--tls-ca");
  if (!ca.ok()) return ca.status();
  ssl.pem_root_certs = std::move(*ca);
  if (!o.tls_cert_file.empty() || !o.tls_key_file.empty()) {
    auto cert = readFile(o.tls_cert_file, "--tls-cert");
    if (!cert.ok()) return cert.status();
    auto key = readFile(o.tls_key_file, "--tls-key");
    if (!key.ok()) return key.status();
    ssl.pem_cert_chain = std::move(*cert);
    ssl.pem_private_key = std::move(*key);
  }
  return grpc::SslCredentials(ssl);
}

RegolithClient::RegolithClient(const std::string& address, bool own_connection)
    : RegolithClient(address, [&] {
        ConnectionOptions o;
        o.own_connection = own_connection;
        return o;
      }()) {}

RegolithClient::RegolithClient(const std::string& address, const ConnectionOptions& options)
    : token_(options.token) {
  grpc::ChannelArguments args;
  // Channels to one address share a connection unless each keeps its own subchannels.
  if (options.own_connection) args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  if (!options.tls_server_name.empty()) args.SetSslTargetNameOverride(options.tls_server_name);
  // Map pages and exports stay well under this; it only keeps a large answer from failing.
  args.SetMaxReceiveMessageSize(kMaxReceiveBytes);
  auto credentials = channelCredentials(options);
  // Bad TLS files surface on the first call, with the reason, rather than as a crash here.
  if (!credentials.ok()) {
    setup_error_ = credentials.status();
    credentials = grpc::InsecureChannelCredentials();
  }
  channel_ = grpc::CreateCustomChannel(address, *credentials, args);
  stub_ = v1::TerrainAdvisor::NewStub(channel_);
  health_ = grpc::health::v1::Health::NewStub(channel_);
  reflection_ = grpc::reflection::v1alpha::ServerReflection::NewStub(channel_);
}

void RegolithClient::authorize(grpc::ClientContext& context) const {
  if (!token_.empty()) context.AddMetadata("authorization", "Bearer " + token_);
}

template <class Request, class Response, class Method>
absl::StatusOr<Response> RegolithClient::unary(Method method, const Request& request,
                                               double timeout_s) {
  grpc::ClientContext ctx;
  authorize(ctx);
  if (!setup_error_.ok()) return setup_error_;
  ctx.set_deadline(deadlineIn(timeout_s));
  Response out;
  if (auto s = fromGrpc((stub_.get()->*method)(&ctx, request, &out)); !s.ok()) return s;
  return out;
}

absl::Status RegolithClient::waitReady(double timeout_s) {
  const auto deadline = deadlineIn(timeout_s);
  absl::Status last = absl::UnavailableError("no answer");
  while (std::chrono::system_clock::now() < deadline) {
    auto status = health("", 1.0);
    if (status.ok() && *status == grpc::health::v1::HealthCheckResponse::SERVING)
      return absl::OkStatus();
    if (!status.ok()) last = status.status();
    std::this_thread::sleep_for(std::chrono::milliseconds(100));
  }
  return absl::UnavailableError(
      absl::StrCat("server not serving within ", timeout_s, " s: ", last.message()));
}

absl::StatusOr<grpc::health::v1::HealthCheckResponse::ServingStatus> RegolithClient::health(
    const std::string& service, double timeout_s) {
  grpc::ClientContext ctx;
  authorize(ctx);
  if (!setup_error_.ok()) return setup_error_;
  ctx.set_deadline(deadlineIn(timeout_s));
  grpc::health::v1::HealthCheckRequest request;
  request.set_service(service);
  grpc::health::v1::HealthCheckResponse response;
  if (auto s = fromGrpc(health_->Check(&ctx, request, &response)); !s.ok()) return s;
  return response.status();
}

absl::StatusOr<std::vector<std::string>> RegolithClient::listServices(double timeout_s) {
  grpc::ClientContext ctx;
  authorize(ctx);
  if (!setup_error_.ok()) return setup_error_;
  ctx.set_deadline(deadlineIn(timeout_s));
  auto stream = reflection_->ServerReflectionInfo(&ctx);
  grpc::reflection::v1alpha::ServerReflectionRequest request;
  request.set_list_services("*");
  stream->Write(request);
  stream->WritesDone();
  std::vector<std::string> names;
  grpc::reflection::v1alpha::ServerReflectionResponse response;
  while (stream->Read(&response)) {
    for (const auto& s : response.list_services_response().service()) names.push_back(s.name());
  }
  if (auto s = fromGrpc(stream->Finish()); !s.ok()) return s;
  return names;
}

absl::StatusOr<v1::ServerInfo> RegolithClient::info(double timeout_s) {
  return unary<v1::GetServerInfoRequest, v1::ServerInfo>(&v1::TerrainAdvisor::Stub::GetServerInfo,
                                                         v1::GetServerInfoRequest(), timeout_s);
}

absl::StatusOr<v1::PlanRoutesResponse> RegolithClient::planRoutes(
    const v1::PlanRoutesRequest& request, double timeout_s) {
  return unary<v1::PlanRoutesRequest, v1::PlanRoutesResponse>(&v1::TerrainAdvisor::Stub::PlanRoutes,
                                                              request, timeout_s);
}

absl::StatusOr<v1::SnapshotInfo> RegolithClient::saveSnapshot(const std::string& name,
                                                              bool overwrite, double timeout_s) {
  v1::SaveSnapshotRequest req;
  req.set_name(name);
  req.set_overwrite(overwrite);
  return unary<v1::SaveSnapshotRequest, v1::SnapshotInfo>(&v1::TerrainAdvisor::Stub::SaveSnapshot,
                                                          req, timeout_s);
}

absl::StatusOr<v1::ListSnapshotsResponse> RegolithClient::listSnapshots(double timeout_s) {
  return unary<v1::ListSnapshotsRequest, v1::ListSnapshotsResponse>(
      &v1::TerrainAdvisor::Stub::ListSnapshots, v1::ListSnapshotsRequest(), timeout_s);
}

absl::StatusOr<std::vector<v1::TerrainEstimate>> RegolithClient::stream(
    const std::vector<v1::TelemetryChunk>& chunks, const StreamOptions& options,
    const std::function<void(const v1::TerrainEstimate&)>& on_estimate) {
  grpc::ClientContext ctx;
  authorize(ctx);
  if (!setup_error_.ok()) return setup_error_;
  auto rw = stub_->StreamTelemetry(&ctx);
  // Writes on their own thread so estimates are read while chunks still go out.
  std::thread writer([&] {
    const auto t0 = std::chrono::steady_clock::now();
    std::int64_t first_ns = -1;
    for (const auto& c : chunks) {
      if (options.speed > 0 && c.imu_size() > 0) {
        if (first_ns < 0) first_ns = c.imu(0).time_ns();
        const double due_s =
            static_cast<double>(c.imu(0).time_ns() - first_ns) * 1e-9 / options.speed;
        std::this_thread::sleep_until(
            t0 + std::chrono::microseconds(static_cast<std::int64_t>(due_s * 1e6)));
      }
      if (!rw->Write(c)) break;  // the server ended the stream; Finish() says why
    }
    rw->WritesDone();
  });
  std::vector<v1::TerrainEstimate> estimates;
  v1::TerrainEstimate e;
  while (rw->Read(&e)) {
    if (on_estimate) on_estimate(e);
    estimates.push_back(e);
  }
  writer.join();
  if (auto s = fromGrpc(rw->Finish()); !s.ok()) return s;
  return estimates;
}

absl::StatusOr<v1::GetMapResponse> RegolithClient::getMap(const v1::GetMapRequest& request,
                                                          double timeout_s) {
  auto i = info(timeout_s);
  if (!i.ok()) return i.status();
  const auto& g = i->map().geometry();
  mapping::GridGeometry grid;
  grid.origin_m = {g.min_x_m(), g.min_y_m()};
  grid.resolution_m = g.resolution_m();
  grid.columns = static_cast<int>(g.columns());
  grid.rows = static_cast<int>(g.rows());
  const auto& r = request.region();
  const bool whole = r.min_x_m() == 0 && r.min_y_m() == 0 && r.max_x_m() == 0 && r.max_y_m() == 0;
  const mapping::Region region =
      whole ? grid.extent()
            : mapping::Region{{r.min_x_m(), r.min_y_m()}, {r.max_x_m(), r.max_y_m()}};
  auto range = mapping::cellsIn(grid, region);
  const auto one = [&](const v1::GetMapRequest& req) {
    return unary<v1::GetMapRequest, v1::GetMapResponse>(&v1::TerrainAdvisor::Stub::GetMap, req,
                                                        timeout_s);
  };
  if (!range.ok()) return one(request);  // the server names what is wrong with the region
  std::uint64_t layers = request.layers().empty() ? 3 : request.layers_size();
  for (int l : request.layers()) {
    if (l == v1::MAP_LAYER_CLASS_PROBABILITY) layers += i->map().classes_size() - 1;
  }
  const std::uint64_t row_values = layers * static_cast<std::uint64_t>(range->columns);
  const int rows_per_page = static_cast<int>(
      std::clamp<std::uint64_t>(kMapPageValues / std::max<std::uint64_t>(1, row_values), 1,
                                static_cast<std::uint64_t>(range->rows)));
  if (rows_per_page >= range->rows) return one(request);

  // Row stripes from north to south, so the values concatenate north-up. Each stripe's bounds
  // sit a quarter cell inside its edges: the server's floor/ceil then picks exactly its rows.
  const double res = grid.resolution_m;
  for (int attempt = 0; attempt < 3; ++attempt) {
    v1::GetMapResponse out;
    bool changed = false;
    for (int top = range->row0 + range->rows; top > range->row0 && !changed; top -= rows_per_page) {
      const int bottom = std::max(range->row0, top - rows_per_page);
      v1::GetMapRequest page = request;
      auto* pr = page.mutable_region();
      pr->set_min_x_m(grid.origin_m.x() + (range->column0 + 0.25) * res);
      pr->set_max_x_m(grid.origin_m.x() + (range->column0 + range->columns - 0.25) * res);
      pr->set_min_y_m(grid.origin_m.y() + (bottom + 0.25) * res);
      pr->set_max_y_m(grid.origin_m.y() + (top - 0.25) * res);
      auto part = one(page);
      if (!part.ok()) return part.status();
      if (out.layers().empty()) {
        out = std::move(*part);
        continue;
      }
      if (part->map_version() != out.map_version() || part->layers_size() != out.layers_size()) {
        changed = true;  // the live map moved on between pages: start again
        break;
      }
      for (int l = 0; l < out.layers_size(); ++l)
        out.mutable_layers(l)->mutable_values()->MergeFrom(part->layers(l).values());
    }
    if (changed) continue;
    auto* geometry = out.mutable_geometry();
    geometry->set_min_x_m(grid.origin_m.x() + range->column0 * res);
    geometry->set_min_y_m(grid.origin_m.y() + range->row0 * res);
    geometry->set_columns(static_cast<std::uint32_t>(range->columns));
    geometry->set_rows(static_cast<std::uint32_t>(range->rows));
    return out;
  }
  return absl::AbortedError(
      "map get: the live map changed while its pages were read, three times; save a snapshot "
      "(map save) and read that with --snapshot");
}

absl::StatusOr<v1::PlanPathResponse> RegolithClient::plan(const v1::PlanPathRequest& request,
                                                          double timeout_s) {
  return unary<v1::PlanPathRequest, v1::PlanPathResponse>(&v1::TerrainAdvisor::Stub::PlanPath,
                                                          request, timeout_s);
}

}  // namespace regolith::clients

namespace regolith::clients {

absl::StatusOr<v1::GetMapResponse> RegolithClient::getMapTile(const v1::GetMapTileRequest& request,
                                                              double timeout_s) {
  return unary<v1::GetMapTileRequest, v1::GetMapResponse>(&v1::TerrainAdvisor::Stub::GetMapTile,
                                                          request, timeout_s);
}

absl::StatusOr<v1::ResetMapResponse> RegolithClient::resetMap(double timeout_s) {
  return unary<v1::ResetMapRequest, v1::ResetMapResponse>(&v1::TerrainAdvisor::Stub::ResetMap,
                                                          v1::ResetMapRequest(), timeout_s);
}

absl::StatusOr<v1::ListModelsResponse> RegolithClient::listModels(double timeout_s) {
  return unary<v1::ListModelsRequest, v1::ListModelsResponse>(&v1::TerrainAdvisor::Stub::ListModels,
                                                              v1::ListModelsRequest(), timeout_s);
}

absl::StatusOr<v1::ModelInfo> RegolithClient::loadModel(const std::string& name, double timeout_s) {
  v1::LoadModelRequest request;
  request.set_name(name);
  return loadModel(request, timeout_s);
}

absl::StatusOr<v1::ModelInfo> RegolithClient::loadModel(const v1::LoadModelRequest& request,
                                                        double timeout_s) {
  return unary<v1::LoadModelRequest, v1::ModelInfo>(&v1::TerrainAdvisor::Stub::LoadModel, request,
                                                    timeout_s);
}

absl::StatusOr<v1::ServerMetrics> RegolithClient::metrics(double timeout_s) {
  return unary<v1::GetMetricsRequest, v1::ServerMetrics>(&v1::TerrainAdvisor::Stub::GetMetrics,
                                                         v1::GetMetricsRequest(), timeout_s);
}

template <class Request, class Update, class Method>
absl::Status RegolithClient::watch(Method method, const Request& request,
                                   const std::function<bool(const Update&)>& on_update,
                                   double max_seconds, WatchControl* control) {
  grpc::ClientContext own;
  grpc::ClientContext& ctx = control ? control->context_ : own;
  authorize(ctx);
  if (!setup_error_.ok()) return setup_error_;
  if (max_seconds > 0) ctx.set_deadline(deadlineIn(max_seconds));
  auto reader = ((*stub_).*method)(&ctx, request);
  Update update;
  bool stopped = false;
  while (reader->Read(&update)) {
    if (!on_update(update)) {
      stopped = true;
      ctx.TryCancel();
      break;
    }
  }
  const grpc::Status s = reader->Finish();
  if ((stopped || (control && control->cancelled_)) &&
      s.error_code() == grpc::StatusCode::CANCELLED)
    return absl::OkStatus();
  if (max_seconds > 0 && s.error_code() == grpc::StatusCode::DEADLINE_EXCEEDED)
    return absl::OkStatus();
  return fromGrpc(s);
}

absl::Status RegolithClient::watchMap(const v1::WatchMapRequest& request,
                                      const std::function<bool(const v1::MapUpdate&)>& on_update,
                                      double max_seconds, WatchControl* control) {
  return watch(&v1::TerrainAdvisor::Stub::WatchMap, request, on_update, max_seconds, control);
}

absl::Status RegolithClient::watchFleet(
    const v1::WatchFleetRequest& request,
    const std::function<bool(const v1::FleetUpdate&)>& on_update, double max_seconds,
    WatchControl* control) {
  return watch(&v1::TerrainAdvisor::Stub::WatchFleet, request, on_update, max_seconds, control);
}

}  // namespace regolith::clients
