#include "regolith/server/TerrainAdvisorService.h"

#include <algorithm>

#include "PlanningCache.h"
#include "absl/strings/str_cat.h"

namespace regolith::server {
grpc::Status toGrpc(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

TerrainAdvisorService::TerrainAdvisorService(std::shared_ptr<ModelRegistry> models,
                                             std::shared_ptr<mapping::DurableMap> map,
                                             std::shared_ptr<mapping::SnapshotLibrary> snapshots,
                                             ServiceOptions options, std::shared_ptr<EventLog> log)
    : models_(std::move(models)),
      durable_(std::move(map)),
      map_(durable_->map()),
      snapshots_(std::move(snapshots)),
      options_(options),
      log_(std::move(log)),
      fleet_(2 * static_cast<std::size_t>(std::max(1, options_.max_streams))),
      planning_(std::make_unique<PlanningCache>()) {
  batcher_ = std::make_unique<WindowBatcher>(options_.batcher, durable_, &metrics_);
}

TerrainAdvisorService::~TerrainAdvisorService() { batcher_.reset(); }

absl::StatusOr<std::shared_ptr<const mapping::MapSnapshot>> TerrainAdvisorService::mapFor(
    const std::string& snapshot) const {
  if (snapshot.empty()) return map_->snapshot();
  if (!snapshots_) {
    return absl::FailedPreconditionError(
        "snapshot: this server keeps no named snapshots (start it with --data-dir)");
  }
  auto loaded = snapshots_->load(snapshot);
  if (!loaded.ok()) {
    return absl::Status(loaded.status().code(),
                        absl::StrCat("snapshot: ", loaded.status().message()));
  }
  return *loaded;
}

absl::StatusOr<std::unique_ptr<TerrainAdvisorService>> TerrainAdvisorService::create(
    std::shared_ptr<ModelRegistry> models, std::shared_ptr<mapping::DurableMap> map,
    std::shared_ptr<mapping::SnapshotLibrary> snapshots, ServiceOptions options,
    std::shared_ptr<EventLog> log) {
  if (!models || !models->active()) {
    return absl::FailedPreconditionError("the service needs an active model");
  }
  if (!map) return absl::FailedPreconditionError("the service needs a map");
  return std::unique_ptr<TerrainAdvisorService>(new TerrainAdvisorService(
      std::move(models), std::move(map), std::move(snapshots), options, std::move(log)));
}

absl::StatusOr<Principal*> TerrainAdvisorService::admit(const grpc::ServerContextBase& context,
                                                        Rpc rpc) const {
  if (!options_.auth) return nullptr;
  const auto& metadata = context.client_metadata();
  const auto it = metadata.find("authorization");
  const absl::string_view value = it == metadata.end()
                                      ? absl::string_view()
                                      : absl::string_view(it->second.data(), it->second.size());
  auto who = options_.auth->authenticate(value);
  absl::Status refused = who.ok() ? Authenticator::authorize(**who, rpc) : who.status();
  if (!refused.ok()) {
    log(LogLevel::kWarning, "request_refused",
        {{"rpc", rpcName(rpc)},
         {"peer", context.peer()},
         {"code", absl::StatusCodeToString(refused.code())},
         {"message", std::string(refused.message())}});
    return refused;
  }
  return *who;
}

absl::Status TerrainAdvisorService::checkRegion(const mapping::GridGeometry& grid,
                                                const mapping::Region& region,
                                                std::size_t layers) const {
  auto range = mapping::cellsIn(grid, region);
  if (!range.ok()) return range.status();
  const auto cells = static_cast<std::uint64_t>(range->rows) * range->columns;
  if (cells > options_.max_region_cells) {
    return absl::ResourceExhaustedError(
        absl::StrCat("region: ", range->columns, " x ", range->rows, " = ", cells,
                     " cells is over this server's limit of ", options_.max_region_cells,
                     " (--max-region-cells; ask for a smaller region or use tiles)"));
  }
  return checkResponseValues(cells, layers);
}

absl::Status TerrainAdvisorService::checkResponseValues(std::uint64_t cells,
                                                        std::size_t layers) const {
  if (cells * layers > options_.max_response_values) {
    return absl::ResourceExhaustedError(absl::StrCat(
        "layers x cells: ", layers, " layers x ", cells, " cells = ", cells * layers,
        " values is over this server's limit of ", options_.max_response_values,
        " per message (--max-response-values; ask for fewer layers or fewer cells, or page "
        "by region)"));
  }
  return absl::OkStatus();
}

}  // namespace regolith::server
