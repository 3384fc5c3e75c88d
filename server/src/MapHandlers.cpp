// The map RPCs: GetMap, GetMapTile, WatchMap and ResetMap.
#include <chrono>
#include <map>
#include <thread>

#include "absl/strings/str_cat.h"
#include "regolith/api/Conversions.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace regolith::server {
namespace {

constexpr int kDefaultTileCells = 256;
constexpr int kDefaultWatchTileCells = 64;
constexpr int kMaxTileCells = 1024;
constexpr std::uint32_t kDefaultWatchIntervalMs = 1000;
constexpr std::uint32_t kMinWatchIntervalMs = 50;

// A tile size from a request: a multiple of the store's tiles (so a changed store tile maps to
// exactly one watched tile), at most kMaxTileCells.
absl::StatusOr<int> tileSizeOf(std::uint32_t requested, int fallback) {
  if (requested == 0) return fallback;
  if (requested % mapping::CellStore::kTileSize != 0 || requested > kMaxTileCells) {
    return absl::InvalidArgumentError(
        absl::StrCat("tile_size_cells: ", requested, " is not a multiple of ",
                     mapping::CellStore::kTileSize, " up to ", kMaxTileCells));
  }
  return static_cast<int>(requested);
}

absl::StatusOr<std::vector<mapping::LayerRequest>> layersOrDefault(
    const google::protobuf::RepeatedField<int>& requested, int classes) {
  auto layers = api::layersOf(requested, classes);
  if (layers.ok() && layers->empty()) {
    *layers = {{mapping::LayerKind::kCost},
               {mapping::LayerKind::kEntropy},
               {mapping::LayerKind::kObservationCount}};
  }
  return layers;
}

}  // namespace

grpc::Status TerrainAdvisorService::GetMap(grpc::ServerContext* context,
                                           const v1::GetMapRequest* request,
                                           v1::GetMapResponse* response) {
  if (auto who = admit(*context, Rpc::kGetMap); !who.ok()) return toGrpc(who.status());
  auto source = mapFor(request->snapshot());
  if (!source.ok()) return toGrpc(source.status());
  const auto snapshot = *source;
  auto region = api::regionOf(request->region(), snapshot->geometry());
  if (!region.ok()) return toGrpc(region.status());
  auto layers = api::layersOf(request->layers(), snapshot->classes());
  if (!layers.ok()) return toGrpc(layers.status());
  if (layers->empty()) {
    *layers = {{mapping::LayerKind::kCost},
               {mapping::LayerKind::kEntropy},
               {mapping::LayerKind::kObservationCount}};
  }
  if (auto s = checkRegion(snapshot->geometry(), *region, layers->size()); !s.ok())
    return toGrpc(s);
  auto raster = mapping::rasterFromSnapshot(*snapshot, *region, *layers);
  if (!raster.ok()) return toGrpc(raster.status());
  api::setGeometry(raster->geometry, response->mutable_geometry());
  response->set_map_version(snapshot->version());
  response->set_frame_name(snapshot->frame().name());
  for (std::size_t b = 0; b < raster->bands.size(); ++b) {
    const auto& band = raster->bands[b];
    auto* out = response->add_layers();
    out->set_layer(api::protoLayer((*layers)[b].kind));
    out->set_name(band.name);
    out->set_class_index(static_cast<std::uint32_t>((*layers)[b].class_index));
    out->mutable_values()->Reserve(static_cast<int>(band.values.size()));
    for (Eigen::Index r = band.values.rows() - 1; r >= 0; --r) {  // north-up
      for (Eigen::Index c = 0; c < band.values.cols(); ++c) out->add_values(band.values(r, c));
    }
  }
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::GetMapTile(grpc::ServerContext* context,
                                               const v1::GetMapTileRequest* request,
                                               v1::GetMapResponse* response) {
  if (auto who = admit(*context, Rpc::kGetMapTile); !who.ok()) return toGrpc(who.status());
  auto size = tileSizeOf(request->tile_size_cells(), kDefaultTileCells);
  if (!size.ok()) return toGrpc(size.status());
  auto source = mapFor(request->snapshot());
  if (!source.ok()) return toGrpc(source.status());
  const auto& snapshot = **source;
  auto layers = layersOrDefault(request->layers(), snapshot.classes());
  if (!layers.ok()) return toGrpc(layers.status());
  auto range =
      api::tileRange(snapshot.geometry(), request->tile_row(), request->tile_column(), *size);
  if (!range.ok()) return toGrpc(range.status());
  if (auto s = checkResponseValues(static_cast<std::uint64_t>(range->rows) * range->columns,
                                   layers->size());
      !s.ok())
    return toGrpc(s);
  api::setGeometry(range->geometry, response->mutable_geometry());
  response->set_map_version(snapshot.version());
  response->set_frame_name(snapshot.frame().name());
  for (const auto& l : *layers) api::layerToProto(snapshot, l, *range, response->add_layers());
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::WatchMap(grpc::ServerContext* context,
                                             const v1::WatchMapRequest* request,
                                             grpc::ServerWriter<v1::MapUpdate>* writer) {
  if (auto who = admit(*context, Rpc::kWatchMap); !who.ok()) return toGrpc(who.status());
  auto size = tileSizeOf(request->tile_size_cells(), kDefaultWatchTileCells);
  if (!size.ok()) return toGrpc(size.status());
  auto layers = layersOrDefault(request->layers(), map_->catalogue().size());
  if (!layers.ok()) return toGrpc(layers.status());
  if (!request->changes_only()) {
    // One tile per message at least: a tile must fit.
    if (auto s = checkResponseValues(static_cast<std::uint64_t>(*size) * *size, layers->size());
        !s.ok())
      return toGrpc(s);
  }
  const auto interval = std::chrono::milliseconds(
      std::max(kMinWatchIntervalMs,
               request->interval_ms() == 0 ? kDefaultWatchIntervalMs : request->interval_ms()));
  const int per_watch_tile = *size / mapping::CellStore::kTileSize;

  // Holding the previous snapshot keeps its tiles shared, so every later write into one of
  // them gives the map a fresh copy: a changed tile is one whose storage differs.
  std::shared_ptr<const mapping::MapSnapshot> previous;
  std::uint64_t resets_seen = durable_->resets();
  const mapping::CellStore empty(map_->catalogue().size(), map_->snapshot()->priorAlpha());
  while (!context->IsCancelled() && !stopping_) {
    const auto started = std::chrono::steady_clock::now();
    const auto current = map_->snapshot();
    if (!previous || current->version() != previous->version()) {
      const auto changed = current->cells().changedTiles(previous ? previous->cells() : empty);
      std::map<std::pair<int, int>, bool> tiles;  // watched tiles, sorted
      for (const auto& t : changed)
        tiles[{t.row / per_watch_tile, t.column / per_watch_tile}] = true;
      v1::MapUpdate update;
      update.set_map_version(current->version());
      update.set_initial(!previous);
      const std::uint64_t resets = durable_->resets();
      update.set_reset(previous && resets != resets_seen);
      resets_seen = resets;
      std::uint64_t values = 0;  // layer values in `update` so far
      for (const auto& [key, unused] : tiles) {
        auto range = api::tileRange(current->geometry(), static_cast<std::uint32_t>(key.first),
                                    static_cast<std::uint32_t>(key.second), *size);
        if (!range.ok()) continue;  // storage beyond the grid's edge never holds cells
        const std::uint64_t tile_values =
            request->changes_only()
                ? 0
                : static_cast<std::uint64_t>(range->rows) * range->columns * layers->size();
        if (update.tiles_size() > 0 && values + tile_values > options_.max_response_values) {
          update.set_more(true);
          if (!writer->Write(update)) return grpc::Status::OK;
          update.clear_tiles();
          update.set_more(false);
          values = 0;
        }
        values += tile_values;
        auto* tile = update.add_tiles();
        tile->set_tile_row(static_cast<std::uint32_t>(key.first));
        tile->set_tile_column(static_cast<std::uint32_t>(key.second));
        api::setGeometry(range->geometry, tile->mutable_geometry());
        if (!request->changes_only()) {
          for (const auto& l : *layers) api::layerToProto(*current, l, *range, tile->add_layers());
        }
      }
      if (!previous || update.tiles_size() > 0) {
        if (!writer->Write(update)) return grpc::Status::OK;  // the viewer went away
      }
      previous = current;
    }
    while (!context->IsCancelled() && !stopping_ &&
           std::chrono::steady_clock::now() - started < interval) {
      std::this_thread::sleep_for(std::min<std::chrono::milliseconds>(
          interval, std::chrono::milliseconds(kMinWatchIntervalMs)));
    }
  }
  if (stopping_) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::ResetMap(grpc::ServerContext* context,
                                             const v1::ResetMapRequest*,
                                             v1::ResetMapResponse* response) {
  if (auto who = admit(*context, Rpc::kResetMap); !who.ok()) return toGrpc(who.status());
  auto reset = durable_->reset();
  if (!reset.ok()) return toGrpc(reset.status());
  const std::uint64_t version = reset->map_version, deleted = reset->observations_deleted;
  response->set_map_version(version);
  response->set_observations_deleted(deleted);
  log(LogLevel::kWarning, "map_reset",
      {{"peer", context->peer()}, {"map_version", version}, {"observations_deleted", deleted}});
  return grpc::Status::OK;
}

}  // namespace regolith::server
