#pragma once
// A thin, blocking client for regolith.v1.TerrainAdvisor, used by the CLI and the end-to-end
// tests. Errors come back as absl::Status with the server's code and message.

#include <grpcpp/grpcpp.h>

#include <atomic>
#include <chrono>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "grpc/reflection/v1alpha/reflection.grpc.pb.h"
#include "regolith/api/Telemetry.h"
#include "regolith/v1/terrain_advisor.grpc.pb.h"

namespace regolith::clients {

absl::Status fromGrpc(const grpc::Status& status);
// A gRPC deadline `seconds` from now.
std::chrono::system_clock::time_point deadlineIn(double seconds);

// Ends a running watchMap or watchFleet from another thread.
class WatchControl {
 public:
  void cancel() {
    cancelled_ = true;
    context_.TryCancel();
  }

 private:
  friend class RegolithClient;
  grpc::ClientContext context_;
  std::atomic<bool> cancelled_{false};
};

// How to reach a server: plain on loopback by default; TLS when `tls_ca_file` is set (mutual
// TLS with a client certificate and key too); a bearer token for servers with --tokens.
struct ConnectionOptions {
  std::string token;
  std::string tls_ca_file;      // PEM of the CA that signed the server's certificate
  std::string tls_cert_file;    // client certificate (mutual TLS)
  std::string tls_key_file;     // its private key
  std::string tls_server_name;  // expected name in the server certificate (default: the host)
  bool own_connection = false;
};

// The channel credentials for `options` (NotFound for an unreadable file).
absl::StatusOr<std::shared_ptr<grpc::ChannelCredentials>> channelCredentials(
    const ConnectionOptions& options);

struct StreamOptions {
  double speed = 0;  // 1 = the log's own pace, 2 = twice as fast, 0 = as fast as possible
};

class RegolithClient {
 public:
  // `own_connection`: a separate HTTP/2 connection rather than one shared with other clients of
  // the same address in this process (the load generator's rovers).
  explicit RegolithClient(const std::string& address, bool own_connection = false);
  RegolithClient(const std::string& address, const ConnectionOptions& options);

  // Adds the bearer token (if any) to a call's metadata; every method here does it.
  void authorize(grpc::ClientContext& context) const;

  // Waits until the server's health service answers SERVING, at most `timeout_s`.
  absl::Status waitReady(double timeout_s);
  // grpc.health.v1 Check for `service` ("" = the whole server): SERVING, NOT_SERVING, ...
  absl::StatusOr<grpc::health::v1::HealthCheckResponse::ServingStatus> health(
      const std::string& service = "", double timeout_s = 5);
  // Service names the server's reflection service lists.
  absl::StatusOr<std::vector<std::string>> listServices(double timeout_s = 5);
  absl::StatusOr<v1::ServerInfo> info(double timeout_s = 10);
  absl::StatusOr<v1::SnapshotInfo> saveSnapshot(const std::string& name, bool overwrite,
                                                double timeout_s = 120);
  absl::StatusOr<v1::ListSnapshotsResponse> listSnapshots(double timeout_s = 10);

  // Streams the chunks and collects every estimate; `on_estimate` sees each as it arrives.
  absl::StatusOr<std::vector<v1::TerrainEstimate>> stream(
      const std::vector<v1::TelemetryChunk>& chunks, const StreamOptions& options = {},
      const std::function<void(const v1::TerrainEstimate&)>& on_estimate = {});

  // A region of any size: fetched in row stripes of at most kMapPageValues layer values each
  // (every server limits one response, see --max-response-values) and stitched into one
  // north-up answer. All pages come from one map version; when the live map changes between
  // pages the read starts again (ABORTED after three tries: read a saved snapshot instead).
  absl::StatusOr<v1::GetMapResponse> getMap(const v1::GetMapRequest& request,
                                            double timeout_s = 30);
  static constexpr std::uint64_t kMapPageValues = 1u << 20;  // 4 MiB of floats
  static constexpr int kMaxReceiveBytes = 256 << 20;
  // Writes the exported file to `path`, and each sidecar the request asked for beside it
  // (`path` + its suffix: a PNG's .legend.json, a GeoTIFF's .aux.xml); returns the export's
  // size in bytes. `on_progress(received, total)` follows the export itself.
  absl::StatusOr<std::uint64_t> exportMap(
      const v1::ExportMapRequest& request, const std::string& path,
      const std::function<void(std::uint64_t, std::uint64_t)>& on_progress = {},
      double timeout_s = 60);
  // One route per risk weight, all on the same map version.
  absl::StatusOr<v1::PlanRoutesResponse> planRoutes(const v1::PlanRoutesRequest& request,
                                                    double timeout_s = 120);
  absl::StatusOr<v1::PlanPathResponse> plan(const v1::PlanPathRequest& request,
                                            double timeout_s = 30);

  absl::StatusOr<v1::GetMapResponse> getMapTile(const v1::GetMapTileRequest& request,
                                                double timeout_s = 30);
  // Calls `on_update` for every update until it returns false, `control->cancel()` is called
  // (from any thread), the server ends the watch, or `max_seconds` pass (0: no limit); all of
  // these end with OK.
  absl::Status watchMap(const v1::WatchMapRequest& request,
                        const std::function<bool(const v1::MapUpdate&)>& on_update,
                        double max_seconds = 0, WatchControl* control = nullptr);
  // The same for the rovers (WatchFleet).
  absl::Status watchFleet(const v1::WatchFleetRequest& request,
                          const std::function<bool(const v1::FleetUpdate&)>& on_update,
                          double max_seconds = 0, WatchControl* control = nullptr);
  absl::StatusOr<v1::ResetMapResponse> resetMap(double timeout_s = 60);
  absl::StatusOr<v1::ListModelsResponse> listModels(double timeout_s = 30);
  absl::StatusOr<v1::ModelInfo> loadModel(const std::string& name, double timeout_s = 60);
  // The same with every field of the request (a novelty operating point of its own).
  absl::StatusOr<v1::ModelInfo> loadModel(const v1::LoadModelRequest& request,
                                          double timeout_s = 60);
  absl::StatusOr<v1::ServerMetrics> metrics(double timeout_s = 10);

  // For callers that drive RPCs themselves (the load generator).
  v1::TerrainAdvisor::Stub& stub() { return *stub_; }

 private:
  template <class Request, class Response, class Method>
  absl::StatusOr<Response> unary(Method method, const Request& request, double timeout_s);
  template <class Request, class Update, class Method>
  absl::Status watch(Method method, const Request& request,
                     const std::function<bool(const Update&)>& on_update, double max_seconds,
                     WatchControl* control);

  std::string token_;
  absl::Status setup_error_;  // an unreadable TLS file, reported by every call
  std::shared_ptr<grpc::Channel> channel_;
  std::unique_ptr<v1::TerrainAdvisor::Stub> stub_;
  std::unique_ptr<grpc::health::v1::Health::Stub> health_;
  std::unique_ptr<grpc::reflection::v1alpha::ServerReflection::Stub> reflection_;
};

}  // namespace regolith::clients
