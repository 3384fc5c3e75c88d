#pragma once
// The regolith.v1.TerrainAdvisor gRPC service over a model registry and one terrain map. Each
// handler converts the request (api/), calls the core and converts the answer back; they are
// split by concern: TelemetryStream.cpp (StreamTelemetry), MapHandlers.cpp (GetMap, tiles,
// watch, reset), ExportHandlers.cpp (exports, snapshots), PlanningHandlers.cpp (routes),
// ModelHandlers.cpp (models, info, metrics), FleetHandlers.cpp (WatchFleet), and this class's
// own file (admission, limits).

#include <atomic>
#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "regolith/mapping/DurableMap.h"
#include "regolith/mapping/SnapshotLibrary.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/server/Auth.h"
#include "regolith/server/EventLog.h"
#include "regolith/server/FleetBoard.h"
#include "regolith/server/ModelRegistry.h"
#include "regolith/server/ServiceMetrics.h"
#include "regolith/server/TelemetrySession.h"
#include "regolith/server/WindowBatcher.h"
#include "regolith/v1/terrain_advisor.grpc.pb.h"

namespace regolith::server {

class PlanningCache;

// absl and gRPC share the canonical status codes; this keeps code and message.
grpc::Status toGrpc(const absl::Status& status);

struct ServiceOptions {
  BatcherOptions batcher;
  double default_plan_seconds = 1.0;  // PlanPath's budget when the request leaves it 0
  // Limits, each refused with RESOURCE_EXHAUSTED naming the limit.
  double max_plan_seconds = 60;                // per PlanPath; per PlanRoutes request in total
  std::uint64_t max_region_cells = 64u << 20;  // GetMap / ExportMap region, in cells
  // Values one GetMap / GetMapTile response may carry (layers x cells), so a short request
  // cannot build a huge answer; 16 Mi values is 64 MiB of floats.
  std::uint64_t max_response_values = 16u << 20;
  StreamLimits stream;     // what one telemetry chunk may expand into
  int max_streams = 2048;  // concurrent telemetry streams, all clients
  // Null: no authentication (the loopback default). Otherwise every RPC needs a token whose
  // roles allow it (see Auth.h); a token's max_streams caps its concurrent streams.
  std::shared_ptr<Authenticator> auth;
};

// StreamTelemetry runs on gRPC's callback API (no thread per stream, see TelemetryStream);
// the other methods are synchronous.
// StreamTelemetry is registered raw (bytes in, bytes out) so the stream parses chunks itself
// and can tell a malformed message from the client's half-close.
class TerrainAdvisorService final
    : public v1::TerrainAdvisor::WithRawCallbackMethod_StreamTelemetry<
          v1::TerrainAdvisor::Service> {
 public:
  // FailedPrecondition without an active model or map. A durable `map` (one with a store)
  // makes every fused estimate durable before it is acknowledged; `snapshots` (optional) keeps
  // named snapshots; `log` (optional) receives the service's events.
  static absl::StatusOr<std::unique_ptr<TerrainAdvisorService>> create(
      std::shared_ptr<ModelRegistry> models, std::shared_ptr<mapping::DurableMap> map,
      std::shared_ptr<mapping::SnapshotLibrary> snapshots = nullptr, ServiceOptions options = {},
      std::shared_ptr<EventLog> log = nullptr);
  ~TerrainAdvisorService() override;

  // Ends map watches so that a graceful shutdown does not wait for them.
  void beginShutdown() { stopping_ = true; }
  const ServiceMetrics& metrics() const { return metrics_; }

  grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* StreamTelemetry(
      grpc::CallbackServerContext* context) override;
  grpc::Status GetMap(grpc::ServerContext* context, const v1::GetMapRequest* request,
                      v1::GetMapResponse* response) override;
  grpc::Status GetMapTile(grpc::ServerContext* context, const v1::GetMapTileRequest* request,
                          v1::GetMapResponse* response) override;
  grpc::Status WatchMap(grpc::ServerContext* context, const v1::WatchMapRequest* request,
                        grpc::ServerWriter<v1::MapUpdate>* writer) override;
  grpc::Status ExportMap(grpc::ServerContext* context, const v1::ExportMapRequest* request,
                         grpc::ServerWriter<v1::FileChunk>* writer) override;
  grpc::Status ResetMap(grpc::ServerContext* context, const v1::ResetMapRequest* request,
                        v1::ResetMapResponse* response) override;
  grpc::Status PlanPath(grpc::ServerContext* context, const v1::PlanPathRequest* request,
                        v1::PlanPathResponse* response) override;
  grpc::Status PlanRoutes(grpc::ServerContext* context, const v1::PlanRoutesRequest* request,
                          v1::PlanRoutesResponse* response) override;
  grpc::Status GetServerInfo(grpc::ServerContext* context, const v1::GetServerInfoRequest* request,
                             v1::ServerInfo* response) override;
  grpc::Status SaveSnapshot(grpc::ServerContext* context, const v1::SaveSnapshotRequest* request,
                            v1::SnapshotInfo* response) override;
  grpc::Status ListSnapshots(grpc::ServerContext* context, const v1::ListSnapshotsRequest* request,
                             v1::ListSnapshotsResponse* response) override;
  grpc::Status ListModels(grpc::ServerContext* context, const v1::ListModelsRequest* request,
                          v1::ListModelsResponse* response) override;
  grpc::Status LoadModel(grpc::ServerContext* context, const v1::LoadModelRequest* request,
                         v1::ModelInfo* response) override;
  grpc::Status GetMetrics(grpc::ServerContext* context, const v1::GetMetricsRequest* request,
                          v1::ServerMetrics* response) override;
  grpc::Status WatchFleet(grpc::ServerContext* context, const v1::WatchFleetRequest* request,
                          grpc::ServerWriter<v1::FleetUpdate>* writer) override;

 private:
  TerrainAdvisorService(std::shared_ptr<ModelRegistry> models,
                        std::shared_ptr<mapping::DurableMap> map,
                        std::shared_ptr<mapping::SnapshotLibrary> snapshots, ServiceOptions options,
                        std::shared_ptr<EventLog> log);
  // The live map's snapshot, or a saved one by name (NotFound, InvalidArgument,
  // FailedPrecondition without a snapshot directory).
  absl::StatusOr<std::shared_ptr<const mapping::MapSnapshot>> mapFor(
      const std::string& snapshot) const;
  // One route on a given snapshot; `share` of the time left before the deadline at most.
  grpc::Status planOn(grpc::ServerContext* context, const v1::PlanPathRequest& request,
                      const std::shared_ptr<const mapping::MapSnapshot>& snapshot, double share,
                      v1::PlanPathResponse* response);
  // The caller's principal (null without authentication), or UNAUTHENTICATED /
  // PERMISSION_DENIED; refusals are logged.
  absl::StatusOr<Principal*> admit(const grpc::ServerContextBase& context, Rpc rpc) const;
  // RESOURCE_EXHAUSTED for a region larger than max_region_cells, or, with `layers` > 0 (a
  // response that carries the values), more than max_response_values layers x cells.
  absl::Status checkRegion(const mapping::GridGeometry& grid, const mapping::Region& region,
                           std::size_t layers = 0) const;
  // RESOURCE_EXHAUSTED when one message would carry more than max_response_values values.
  absl::Status checkResponseValues(std::uint64_t cells, std::size_t layers) const;
  void log(LogLevel level, absl::string_view event, const nlohmann::json& fields) const {
    if (log_) log_->log(level, event, fields);
  }

  std::shared_ptr<ModelRegistry> models_;
  std::shared_ptr<mapping::DurableMap> durable_;
  std::shared_ptr<mapping::TerrainMap> map_;  // durable_'s map, for reading
  std::shared_ptr<mapping::SnapshotLibrary> snapshots_;
  ServiceOptions options_;
  std::shared_ptr<EventLog> log_;
  ServiceMetrics metrics_;
  FleetBoard fleet_;
  std::atomic<bool> stopping_{false};
  std::unique_ptr<PlanningCache> planning_;  // cost fields and roadmaps between queries
  // Last: destroyed first, so queued windows still fuse into a live map and store.
  std::unique_ptr<WindowBatcher> batcher_;
};

}  // namespace regolith::server
