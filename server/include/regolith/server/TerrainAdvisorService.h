#pragma once
// The regolith.v1.TerrainAdvisor gRPC service over one model bundle and one terrain map.

#include <map>
#include <memory>
#include <mutex>
#include <string>

#include "regolith/classifier/ModelBundle.h"
#include "regolith/mapping/MapStore.h"
#include "regolith/mapping/SnapshotLibrary.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/server/TelemetrySession.h"
#include "regolith/v1/terrain_advisor.grpc.pb.h"

namespace regolith::server {

// absl and gRPC share the canonical status codes; this keeps code and message.
grpc::Status toGrpc(const absl::Status& status);

class TerrainAdvisorService final : public v1::TerrainAdvisor::Service {
 public:
  // FailedPrecondition when the model's classes differ from the map's catalogue.
  // `store` (optional) makes every fused estimate durable before it is acknowledged.
  static absl::StatusOr<std::unique_ptr<TerrainAdvisorService>> create(
      std::shared_ptr<const classifier::ModelBundle> bundle,
      std::shared_ptr<mapping::TerrainMap> map, std::shared_ptr<mapping::MapStore> store = nullptr,
      std::shared_ptr<mapping::SnapshotLibrary> snapshots = nullptr);

  grpc::Status StreamTelemetry(
      grpc::ServerContext* context,
      grpc::ServerReaderWriter<v1::TerrainEstimate, v1::TelemetryChunk>* stream) override;
  grpc::Status GetMap(grpc::ServerContext* context, const v1::GetMapRequest* request,
                      v1::GetMapResponse* response) override;
  grpc::Status ExportMap(grpc::ServerContext* context, const v1::ExportMapRequest* request,
                         grpc::ServerWriter<v1::FileChunk>* writer) override;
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

 private:
  TerrainAdvisorService(std::shared_ptr<const classifier::ModelBundle> bundle,
                        std::shared_ptr<mapping::TerrainMap> map,
                        std::shared_ptr<mapping::MapStore> store,
                        std::shared_ptr<mapping::SnapshotLibrary> snapshots, ModelInputs inputs);
  // The live map's snapshot, or a saved one by name (NotFound, InvalidArgument,
  // FailedPrecondition without a snapshot directory).
  absl::StatusOr<std::shared_ptr<const mapping::MapSnapshot>> mapFor(
      const std::string& snapshot) const;
  // One route on a given snapshot; `share` of the time left before the deadline at most.
  grpc::Status planOn(grpc::ServerContext* context, const v1::PlanPathRequest& request,
                      const std::shared_ptr<const mapping::MapSnapshot>& snapshot, double share,
                      v1::PlanPathResponse* response);
  // Fuses and stores under one lock, so the store's order is the fusion order (replay is exact).
  absl::StatusOr<int> fuseDurably(const std::string& rover_id,
                                  mapping::TerrainObservation observation);
  // The PRM*-family roadmap for this map version and cost setting (built on first use).
  std::shared_ptr<planner::RoadmapPlanner> roadmapFor(const std::string& map_key,
                                                      const planner::CostOptions& cost,
                                                      planner::PlannerKind kind,
                                                      planner::CostField field);

  std::shared_ptr<const classifier::ModelBundle> bundle_;
  std::shared_ptr<mapping::TerrainMap> map_;
  std::shared_ptr<mapping::MapStore> store_;
  std::shared_ptr<mapping::SnapshotLibrary> snapshots_;
  std::mutex fuse_mutex_;
  ModelInputs inputs_;
  std::mutex roadmaps_mutex_;
  std::map<std::string, std::shared_ptr<planner::RoadmapPlanner>> roadmaps_;
};

}  // namespace regolith::server
