// Files and snapshots: ExportMap (GeoTIFF / COG / PNG / OctoMap, staged in a private folder
// and streamed in chunks), SaveSnapshot, ListSnapshots.
#include <filesystem>
#include <fstream>
#include <random>

#include "PlanningCache.h"
#include "absl/strings/str_cat.h"
#include "regolith/api/Conversions.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/TerrainOctree.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace regolith::server {
namespace {

constexpr std::size_t kFileChunkBytes = 1 << 20;  // well under gRPC's 4 MiB default

void entryToProto(const mapping::SnapshotEntry& e, v1::SnapshotInfo* out) {
  out->set_name(e.name);
  out->set_map_version(e.map_version);
  out->set_observed_cells(e.observed_cells);
  out->set_size_bytes(e.bytes);
  out->set_saved_unix_ms(e.saved_unix_ms);
}

}  // namespace

grpc::Status TerrainAdvisorService::ExportMap(grpc::ServerContext* context,
                                              const v1::ExportMapRequest* request,
                                              grpc::ServerWriter<v1::FileChunk>* writer) {
  if (auto who = admit(*context, Rpc::kExportMap); !who.ok()) return toGrpc(who.status());
  namespace fs = std::filesystem;
  auto source = mapFor(request->snapshot());
  if (!source.ok()) return toGrpc(source.status());
  const auto snapshot = *source;
  auto region = api::regionOf(request->region(), snapshot->geometry());
  if (!region.ok()) return toGrpc(region.status());
  if (auto s = checkRegion(snapshot->geometry(), *region); !s.ok()) return toGrpc(s);
  std::random_device rd;
  const fs::path dir = fs::temp_directory_path() / absl::StrCat("regolith-export-", rd(), rd());
  fs::create_directories(dir);
  struct Cleanup {
    fs::path p;
    ~Cleanup() {
      std::error_code ec;
      fs::remove_all(p, ec);
    }
  } cleanup{dir};

  std::string name, media;
  absl::Status written;
  const bool raster =
      request->format() == v1::EXPORT_FORMAT_GEOTIFF || request->format() == v1::EXPORT_FORMAT_COG;
  if (request->has_pricing() && !raster) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        "pricing: only GeoTIFF and COG exports carry the planner's cost band");
  }
  switch (request->format()) {
    case v1::EXPORT_FORMAT_GEOTIFF:
    case v1::EXPORT_FORMAT_COG: {
      auto layers = api::layersOf(request->layers(), snapshot->classes());
      if (!layers.ok()) return toGrpc(layers.status());
      auto compression = api::compressionOf(*request);
      if (!compression.ok()) return toGrpc(compression.status());
      // Rehearsal: the planner's own cost per metre under the asked pricing, from the field the
      // planner would use (the same cache).
      mapping::ExportExtras extras;
      if (request->has_pricing()) {
        auto cost = api::costOptionsOf(request->pricing());
        if (!cost.ok()) return toGrpc(cost.status());
        auto field =
            planning_->costField({request->snapshot(), snapshot->version()}, snapshot, *cost);
        if (!field.ok()) {
          return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                              absl::StrCat("pricing: ", field.status().message()));
        }
        extras = api::pricingExtras(**field);
      }
      name = "map.tif", media = "image/tiff; application=geotiff";
      written = request->format() == v1::EXPORT_FORMAT_COG
                    ? mapping::writeCloudOptimisedGeoTiff((dir / name).string(), *snapshot, *region,
                                                          *layers, *compression, extras)
                    : mapping::writeGeoTiff((dir / name).string(), *snapshot, *region, *layers,
                                            *compression, extras);
      break;
    }
    case v1::EXPORT_FORMAT_PNG:
    case v1::EXPORT_FORMAT_PNG_COST:
    case v1::EXPORT_FORMAT_PNG_ENTROPY: {
      name = "map.png", media = "image/png";
      const auto kind =
          request->format() == v1::EXPORT_FORMAT_PNG_COST      ? mapping::PreviewKind::kCost
          : request->format() == v1::EXPORT_FORMAT_PNG_ENTROPY ? mapping::PreviewKind::kEntropy
                                                               : mapping::PreviewKind::kClass;
      written = mapping::writePreviewPng((dir / name).string(), *snapshot, *region, kind);
      break;
    }
    case v1::EXPORT_FORMAT_OCTOMAP:
    case v1::EXPORT_FORMAT_OCTOMAP_COST:
      name = "map.ot", media = "application/octet-stream";
      written = mapping::writeOctomap((dir / name).string(), *snapshot, *region,
                                      request->format() == v1::EXPORT_FORMAT_OCTOMAP_COST
                                          ? mapping::OctreeColouring::kCost
                                          : mapping::OctreeColouring::kClass);
      break;
    case v1::EXPORT_FORMAT_TERRAIN_OCTREE:
      name = "terrain.ot", media = "application/octet-stream";
      written = mapping::writeTerrainOctree((dir / name).string(), *snapshot, *region);
      break;
    default:
      return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                          absl::StrCat("format: ", static_cast<int>(request->format()),
                                       " is not an export format"));
  }
  if (!written.ok()) return toGrpc(written);
  std::ifstream in(dir / name, std::ios::binary);
  const auto size = fs::file_size(dir / name);
  std::string buffer(kFileChunkBytes, '\0');
  std::uint64_t offset = 0;
  do {
    if (context->IsCancelled())
      return grpc::Status(grpc::StatusCode::CANCELLED, "export cancelled");
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const auto n = static_cast<std::size_t>(in.gcount());
    v1::FileChunk chunk;
    if (offset == 0) {
      chunk.set_file_name(name);
      chunk.set_media_type(media);
      chunk.set_total_size_bytes(size);
    }
    chunk.set_offset_bytes(offset);
    chunk.set_data(buffer.data(), n);
    if (!writer->Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    offset += n;
  } while (offset < size);
  metrics_.exported();
  log(LogLevel::kInfo, "map_exported",
      {{"file", name}, {"bytes", size}, {"map_version", snapshot->version()}});
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::SaveSnapshot(grpc::ServerContext* context,
                                                 const v1::SaveSnapshotRequest* request,
                                                 v1::SnapshotInfo* response) {
  if (auto who = admit(*context, Rpc::kSaveSnapshot); !who.ok()) return toGrpc(who.status());
  if (!snapshots_) {
    return toGrpc(absl::FailedPreconditionError(
        "this server keeps no named snapshots (start it with --data-dir)"));
  }
  auto saved = snapshots_->save(request->name(), *map_->snapshot(), request->overwrite());
  if (!saved.ok()) {
    return toGrpc(
        absl::Status(saved.status().code(), absl::StrCat("name: ", saved.status().message())));
  }
  entryToProto(*saved, response);
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::ListSnapshots(grpc::ServerContext* context,
                                                  const v1::ListSnapshotsRequest*,
                                                  v1::ListSnapshotsResponse* response) {
  if (auto who = admit(*context, Rpc::kListSnapshots); !who.ok()) return toGrpc(who.status());
  if (!snapshots_) return grpc::Status::OK;
  auto entries = snapshots_->list();
  if (!entries.ok()) return toGrpc(entries.status());
  for (const auto& e : *entries) entryToProto(e, response->add_snapshots());
  return grpc::Status::OK;
}

}  // namespace regolith::server
