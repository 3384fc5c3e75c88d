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

// The file an export request asks for, written into `dir`.
struct ExportedFile {
  std::string name, media_type;
};

absl::StatusOr<ExportedFile> writeExport(
    const v1::ExportMapRequest& request,
    const std::shared_ptr<const mapping::MapSnapshot>& snapshot, const mapping::Region& region,
    PlanningCache& planning, const std::filesystem::path& dir) {
  const auto format = request.format();
  const bool raster = format == v1::EXPORT_FORMAT_GEOTIFF || format == v1::EXPORT_FORMAT_COG;
  if (request.has_pricing() && !raster) {
    return absl::InvalidArgumentError(
        "pricing: only GeoTIFF and COG exports carry the planner's cost band");
  }
  switch (format) {
    case v1::EXPORT_FORMAT_GEOTIFF:
    case v1::EXPORT_FORMAT_COG: {
      auto layers = api::layersOf(request.layers(), snapshot->classes());
      if (!layers.ok()) return layers.status();
      auto compression = api::compressionOf(request);
      if (!compression.ok()) return compression.status();
      // Rehearsal: the planner's own cost per metre under the asked pricing, from the field the
      // planner would use (the same cache).
      mapping::ExportExtras extras;
      if (request.has_pricing()) {
        auto cost = api::costOptionsOf(request.pricing());
        if (!cost.ok()) return cost.status();
        auto field = planning.costField({request.snapshot(), snapshot->version()}, snapshot, *cost);
        if (!field.ok()) {
          return absl::InvalidArgumentError(absl::StrCat("pricing: ", field.status().message()));
        }
        extras = api::pricingExtras(**field);
      }
      const ExportedFile file{"map.tif", "image/tiff; application=geotiff"};
      const auto path = (dir / file.name).string();
      auto written =
          format == v1::EXPORT_FORMAT_COG
              ? mapping::writeCloudOptimisedGeoTiff(path, *snapshot, region, *layers, *compression,
                                                    extras)
              : mapping::writeGeoTiff(path, *snapshot, region, *layers, *compression, extras);
      if (!written.ok()) return written;
      return file;
    }
    case v1::EXPORT_FORMAT_PNG:
    case v1::EXPORT_FORMAT_PNG_COST:
    case v1::EXPORT_FORMAT_PNG_ENTROPY: {
      const ExportedFile file{"map.png", "image/png"};
      const auto kind = format == v1::EXPORT_FORMAT_PNG_COST      ? mapping::PreviewKind::kCost
                        : format == v1::EXPORT_FORMAT_PNG_ENTROPY ? mapping::PreviewKind::kEntropy
                                                                  : mapping::PreviewKind::kClass;
      auto written = mapping::writePreviewPng((dir / file.name).string(), *snapshot, region, kind);
      if (!written.ok()) return written;
      return file;
    }
    case v1::EXPORT_FORMAT_OCTOMAP:
    case v1::EXPORT_FORMAT_OCTOMAP_COST: {
      const ExportedFile file{"map.ot", "application/octet-stream"};
      auto written = mapping::writeOctomap((dir / file.name).string(), *snapshot, region,
                                           format == v1::EXPORT_FORMAT_OCTOMAP_COST
                                               ? mapping::OctreeColouring::kCost
                                               : mapping::OctreeColouring::kClass);
      if (!written.ok()) return written;
      return file;
    }
    case v1::EXPORT_FORMAT_TERRAIN_OCTREE: {
      const ExportedFile file{"terrain.ot", "application/octet-stream"};
      auto written = mapping::writeTerrainOctree((dir / file.name).string(), *snapshot, region);
      if (!written.ok()) return written;
      return file;
    }
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("format: ", static_cast<int>(format), " is not an export format"));
  }
}

// Streams the file in chunks; the first names it and gives its size and media type.
grpc::Status streamFile(const std::filesystem::path& path, const ExportedFile& file,
                        grpc::ServerContext& context, grpc::ServerWriter<v1::FileChunk>& writer,
                        const std::string& sidecar_suffix = "") {
  std::ifstream in(path, std::ios::binary);
  const auto size = std::filesystem::file_size(path);
  std::string buffer(kFileChunkBytes, '\0');
  std::uint64_t offset = 0;
  do {
    if (context.IsCancelled()) return grpc::Status(grpc::StatusCode::CANCELLED, "export cancelled");
    in.read(buffer.data(), static_cast<std::streamsize>(buffer.size()));
    const auto n = static_cast<std::size_t>(in.gcount());
    v1::FileChunk chunk;
    if (offset == 0) {
      chunk.set_file_name(file.name);
      chunk.set_media_type(file.media_type);
      chunk.set_total_size_bytes(size);
    }
    chunk.set_offset_bytes(offset);
    chunk.set_data(buffer.data(), n);
    if (!sidecar_suffix.empty()) chunk.set_sidecar_suffix(sidecar_suffix);
    if (!writer.Write(chunk)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    offset += n;
  } while (offset < size);
  return grpc::Status::OK;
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
  auto file = writeExport(*request, snapshot, *region, *planning_, dir);
  if (!file.ok()) return toGrpc(file.status());
  const auto path = dir / file->name;
  const auto size = fs::file_size(path);
  if (auto streamed = streamFile(path, *file, *context, *writer); !streamed.ok()) return streamed;
  for (const char* suffix : {".legend.json", ".aux.xml"}) {
    const fs::path sidecar = dir / (file->name + suffix);
    if (!request->with_sidecars() || !fs::exists(sidecar)) continue;
    const ExportedFile side{file->name + suffix, std::string(suffix) == ".aux.xml"
                                                     ? "application/xml"
                                                     : "application/json"};
    if (auto streamed = streamFile(sidecar, side, *context, *writer, suffix); !streamed.ok())
      return streamed;
  }
  metrics_.exported();
  log(LogLevel::kInfo, "map_exported",
      {{"file", file->name}, {"bytes", size}, {"map_version", snapshot->version()}});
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
  api::snapshotToProto(*saved, response);
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::ListSnapshots(grpc::ServerContext* context,
                                                  const v1::ListSnapshotsRequest*,
                                                  v1::ListSnapshotsResponse* response) {
  if (auto who = admit(*context, Rpc::kListSnapshots); !who.ok()) return toGrpc(who.status());
  if (!snapshots_) return grpc::Status::OK;
  auto entries = snapshots_->list();
  if (!entries.ok()) return toGrpc(entries.status());
  for (const auto& e : *entries) api::snapshotToProto(e, response->add_snapshots());
  return grpc::Status::OK;
}

}  // namespace regolith::server
