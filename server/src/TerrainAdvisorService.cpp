#include "regolith/server/TerrainAdvisorService.h"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>

#include "absl/strings/str_cat.h"
#include "regolith/mapping/Export.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/server/Conversions.h"

namespace regolith::server {
namespace {

constexpr std::size_t kFileChunkBytes = 1 << 20;  // well under gRPC's 4 MiB default
constexpr double kDefaultPlanSeconds = 1.0;
const char* kVersion = "0.1.0";

absl::StatusOr<mapping::Region> regionOf(const v1::Region& r, const mapping::GridGeometry& g) {
  if (r.min_x_m() == 0 && r.min_y_m() == 0 && r.max_x_m() == 0 && r.max_y_m() == 0)
    return g.extent();
  return mapping::Region{{r.min_x_m(), r.min_y_m()}, {r.max_x_m(), r.max_y_m()}};
}

absl::StatusOr<std::vector<mapping::LayerRequest>> layersOf(
    const google::protobuf::RepeatedField<int>& layers, int classes) {
  std::vector<mapping::LayerRequest> out;
  for (int i = 0; i < layers.size(); ++i) {
    switch (static_cast<v1::MapLayer>(layers[i])) {
      case v1::MAP_LAYER_COST:
        out.push_back({mapping::LayerKind::kCost});
        break;
      case v1::MAP_LAYER_ENTROPY:
        out.push_back({mapping::LayerKind::kEntropy});
        break;
      case v1::MAP_LAYER_OBSERVATION_COUNT:
        out.push_back({mapping::LayerKind::kObservationCount});
        break;
      case v1::MAP_LAYER_ARGMAX_CLASS:
        out.push_back({mapping::LayerKind::kArgmaxClass});
        break;
      case v1::MAP_LAYER_EPISTEMIC:
        out.push_back({mapping::LayerKind::kEpistemic});
        break;
      case v1::MAP_LAYER_ELEVATION:
        out.push_back({mapping::LayerKind::kElevation});
        break;
      case v1::MAP_LAYER_CLASSIFIER_ENTROPY:
        out.push_back({mapping::LayerKind::kClassifierEntropy});
        break;
      case v1::MAP_LAYER_MUTUAL_INFORMATION:
        out.push_back({mapping::LayerKind::kMutualInformation});
        break;
      case v1::MAP_LAYER_LAST_UPDATE:
        out.push_back({mapping::LayerKind::kLastUpdate});
        break;
      case v1::MAP_LAYER_RISK_COST:
        out.push_back({mapping::LayerKind::kRiskCost});
        break;
      case v1::MAP_LAYER_CLASS_PROBABILITY:
        for (int k = 0; k < classes; ++k) out.push_back({mapping::LayerKind::kClassProbability, k});
        break;
      default:
        return absl::InvalidArgumentError(
            absl::StrCat("layers[", i, "]: ", layers[i], " is not a map layer"));
    }
  }
  return out;
}

v1::MapLayer protoLayer(mapping::LayerKind kind) {
  switch (kind) {
    case mapping::LayerKind::kCost:
      return v1::MAP_LAYER_COST;
    case mapping::LayerKind::kEntropy:
      return v1::MAP_LAYER_ENTROPY;
    case mapping::LayerKind::kObservationCount:
      return v1::MAP_LAYER_OBSERVATION_COUNT;
    case mapping::LayerKind::kClassProbability:
      return v1::MAP_LAYER_CLASS_PROBABILITY;
    case mapping::LayerKind::kArgmaxClass:
      return v1::MAP_LAYER_ARGMAX_CLASS;
    case mapping::LayerKind::kEpistemic:
      return v1::MAP_LAYER_EPISTEMIC;
    case mapping::LayerKind::kElevation:
      return v1::MAP_LAYER_ELEVATION;
    case mapping::LayerKind::kClassifierEntropy:
      return v1::MAP_LAYER_CLASSIFIER_ENTROPY;
    case mapping::LayerKind::kMutualInformation:
      return v1::MAP_LAYER_MUTUAL_INFORMATION;
    case mapping::LayerKind::kLastUpdate:
      return v1::MAP_LAYER_LAST_UPDATE;
    case mapping::LayerKind::kRiskCost:
      return v1::MAP_LAYER_RISK_COST;
  }
  return v1::MAP_LAYER_UNSPECIFIED;
}

void setGeometry(const mapping::GridGeometry& g, v1::GridGeometry* out) {
  out->set_min_x_m(g.origin_m.x());
  out->set_min_y_m(g.origin_m.y());
  out->set_resolution_m(g.resolution_m);
  out->set_columns(static_cast<std::uint32_t>(g.columns));
  out->set_rows(static_cast<std::uint32_t>(g.rows));
}

absl::StatusOr<planner::PlannerKind> plannerOf(v1::Planner p) {
  using planner::PlannerKind;
  switch (p) {
    case v1::PLANNER_UNSPECIFIED:
    case v1::PLANNER_INFORMED_RRT_STAR:
      return PlannerKind::kInformedRrtStar;
    case v1::PLANNER_RRT_STAR:
      return PlannerKind::kRrtStar;
    case v1::PLANNER_BIT_STAR:
      return PlannerKind::kBitStar;
    case v1::PLANNER_PRM_STAR:
      return PlannerKind::kPrmStar;
    case v1::PLANNER_RRT_CONNECT:
      return PlannerKind::kRrtConnect;
    case v1::PLANNER_ABIT_STAR:
      return PlannerKind::kAbitStar;
    case v1::PLANNER_AIT_STAR:
      return PlannerKind::kAitStar;
    case v1::PLANNER_LAZY_PRM_STAR:
      return PlannerKind::kLazyPrmStar;
    case v1::PLANNER_FMT_STAR:
      return PlannerKind::kFmtStar;
    default:
      return absl::NotFoundError(
          absl::StrCat("planner: ", static_cast<int>(p), " is not a known planner"));
  }
}

}  // namespace

grpc::Status toGrpc(const absl::Status& status) {
  if (status.ok()) return grpc::Status::OK;
  return grpc::Status(static_cast<grpc::StatusCode>(status.code()), std::string(status.message()));
}

TerrainAdvisorService::TerrainAdvisorService(std::shared_ptr<const classifier::ModelBundle> bundle,
                                             std::shared_ptr<mapping::TerrainMap> map,
                                             std::shared_ptr<mapping::MapStore> store,
                                             std::shared_ptr<mapping::SnapshotLibrary> snapshots,
                                             ModelInputs inputs)
    : bundle_(std::move(bundle)),
      map_(std::move(map)),
      store_(std::move(store)),
      snapshots_(std::move(snapshots)),
      inputs_(std::move(inputs)) {}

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

absl::StatusOr<int> TerrainAdvisorService::fuseDurably(const std::string& rover_id,
                                                       mapping::TerrainObservation observation) {
  observation.track_m = mapping::thinTrack(observation.track_m, map_->geometry().resolution_m / 4);
  std::lock_guard lock(fuse_mutex_);
  auto fused = map_->fuse(observation);
  if (!fused.ok()) return fused.status();
  if (store_ && fused->cells_updated > 0) {
    if (auto s = store_->append(rover_id, observation); !s.ok()) return s;
  }
  return fused->cells_updated;
}

absl::StatusOr<std::unique_ptr<TerrainAdvisorService>> TerrainAdvisorService::create(
    std::shared_ptr<const classifier::ModelBundle> bundle, std::shared_ptr<mapping::TerrainMap> map,
    std::shared_ptr<mapping::MapStore> store, std::shared_ptr<mapping::SnapshotLibrary> snapshots) {
  if (bundle->info().class_names != map->catalogue().names()) {
    std::string model, catalogue;
    for (const auto& n : bundle->info().class_names) model += " " + n;
    for (const auto& n : map->catalogue().names()) catalogue += " " + n;
    return absl::FailedPreconditionError(absl::StrCat(
        "model classes [", model, " ] differ from the map catalogue [", catalogue, " ]"));
  }
  auto inputs = ModelInputs::fromBundle(bundle->info());
  if (!inputs.ok()) return inputs.status();
  return std::unique_ptr<TerrainAdvisorService>(
      new TerrainAdvisorService(std::move(bundle), std::move(map), std::move(store),
                                std::move(snapshots), std::move(*inputs)));
}

grpc::Status TerrainAdvisorService::StreamTelemetry(
    grpc::ServerContext* context,
    grpc::ServerReaderWriter<v1::TerrainEstimate, v1::TelemetryChunk>* stream) {
  TelemetrySession session(*bundle_, inputs_, map_->frame().name(),
                           [this](const std::string& rover, mapping::TerrainObservation o) {
                             return fuseDurably(rover, std::move(o));
                           });
  v1::TelemetryChunk chunk;
  while (stream->Read(&chunk)) {
    if (context->IsCancelled())
      return grpc::Status(grpc::StatusCode::CANCELLED, "stream cancelled by the client");
    auto estimates = session.ingest(chunk);
    if (!estimates.ok()) return toGrpc(estimates.status());
    for (const auto& e : *estimates) {
      if (!stream->Write(e)) return grpc::Status(grpc::StatusCode::CANCELLED, "client went away");
    }
  }
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::GetMap(grpc::ServerContext*, const v1::GetMapRequest* request,
                                           v1::GetMapResponse* response) {
  auto source = mapFor(request->snapshot());
  if (!source.ok()) return toGrpc(source.status());
  const auto snapshot = *source;
  auto region = regionOf(request->region(), snapshot->geometry());
  if (!region.ok()) return toGrpc(region.status());
  auto layers = layersOf(request->layers(), snapshot->classes());
  if (!layers.ok()) return toGrpc(layers.status());
  if (layers->empty()) {
    *layers = {{mapping::LayerKind::kCost},
               {mapping::LayerKind::kEntropy},
               {mapping::LayerKind::kObservationCount}};
  }
  auto raster = mapping::rasterFromSnapshot(*snapshot, *region, *layers);
  if (!raster.ok()) return toGrpc(raster.status());
  setGeometry(raster->geometry, response->mutable_geometry());
  response->set_map_version(snapshot->version());
  response->set_frame_name(snapshot->frame().name());
  for (std::size_t b = 0; b < raster->bands.size(); ++b) {
    const auto& band = raster->bands[b];
    auto* out = response->add_layers();
    out->set_layer(protoLayer((*layers)[b].kind));
    out->set_name(band.name);
    out->set_class_index(static_cast<std::uint32_t>((*layers)[b].class_index));
    out->mutable_values()->Reserve(static_cast<int>(band.values.size()));
    for (Eigen::Index r = band.values.rows() - 1; r >= 0; --r) {  // north-up
      for (Eigen::Index c = 0; c < band.values.cols(); ++c) out->add_values(band.values(r, c));
    }
  }
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::ExportMap(grpc::ServerContext* context,
                                              const v1::ExportMapRequest* request,
                                              grpc::ServerWriter<v1::FileChunk>* writer) {
  namespace fs = std::filesystem;
  auto source = mapFor(request->snapshot());
  if (!source.ok()) return toGrpc(source.status());
  const auto snapshot = *source;
  auto region = regionOf(request->region(), snapshot->geometry());
  if (!region.ok()) return toGrpc(region.status());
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
  switch (request->format()) {
    case v1::EXPORT_FORMAT_GEOTIFF:
    case v1::EXPORT_FORMAT_COG: {
      auto layers = layersOf(request->layers(), snapshot->classes());
      if (!layers.ok()) return toGrpc(layers.status());
      auto raster = mapping::rasterFromSnapshot(*snapshot, *region, *layers);
      if (!raster.ok()) return toGrpc(raster.status());
      name = "map.tif", media = "image/tiff; application=geotiff";
      written = request->format() == v1::EXPORT_FORMAT_COG
                    ? mapping::writeCloudOptimisedGeoTiff((dir / name).string(), *raster)
                    : mapping::writeGeoTiff((dir / name).string(), *raster);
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
      name = "map.ot", media = "application/octet-stream";
      written = mapping::writeOctomap((dir / name).string(), *snapshot, *region);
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
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::PlanPath(grpc::ServerContext* context,
                                             const v1::PlanPathRequest* request,
                                             v1::PlanPathResponse* response) {
  auto source = mapFor(request->snapshot());
  if (!source.ok()) return toGrpc(source.status());
  return planOn(context, *request, *source, 1.0, response);
}

grpc::Status TerrainAdvisorService::PlanRoutes(grpc::ServerContext* context,
                                               const v1::PlanRoutesRequest* request,
                                               v1::PlanRoutesResponse* response) {
  const int n = request->risk_weights_size();
  if (n < 1 || n > 16) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("risk_weights: 1 to 16 values, got ", n));
  }
  auto source = mapFor(request->base().snapshot());  // one version for every route
  if (!source.ok()) return toGrpc(source.status());
  for (int i = 0; i < n; ++i) {
    v1::PlanPathRequest one = request->base();
    one.set_risk_weight(request->risk_weights(i));
    auto* route = response->add_routes();
    // The routes still to plan share the time left before the deadline equally.
    const auto s = planOn(context, one, *source, 1.0 / (n - i), route);
    if (!s.ok()) {
      return grpc::Status(s.error_code(),
                          absl::StrCat("risk_weights[", i, "]: ", s.error_message()));
    }
  }
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::planOn(
    grpc::ServerContext* context, const v1::PlanPathRequest& req,
    const std::shared_ptr<const mapping::MapSnapshot>& snapshot, double share,
    v1::PlanPathResponse* response) {
  const v1::PlanPathRequest* request = &req;
  auto kind = plannerOf(request->planner());
  if (!kind.ok()) return toGrpc(kind.status());
  if (request->time_budget_s() < 0) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("time_budget_s must be > 0, got ", request->time_budget_s()));
  }
  planner::CostOptions cost;
  cost.risk_weight = request->risk_weight();
  cost.cvar_alpha = request->cvar_alpha();
  cost.unknown_cells = request->unknown_cells() == v1::UNKNOWN_CELL_POLICY_FORBIDDEN
                           ? planner::UnknownCellPolicy::kForbidden
                           : planner::UnknownCellPolicy::kPrior;
  auto field = planner::CostField::build(snapshot, cost);
  if (!field.ok()) return toGrpc(field.status());

  planner::PlanRequest plan;
  plan.start = {request->start().x_m(), request->start().y_m()};
  plan.goal = {request->goal().x_m(), request->goal().y_m()};
  plan.planner = *kind;
  plan.time_budget_s =
      request->time_budget_s() > 0 ? request->time_budget_s() : kDefaultPlanSeconds;
  // The client's deadline caps the budget, leaving a little time to answer.
  const auto remaining =
      std::chrono::duration<double>(context->deadline() - std::chrono::system_clock::now()).count();
  if (remaining * share < plan.time_budget_s) plan.time_budget_s = remaining * share * 0.9;
  if (plan.time_budget_s <= 0) {
    return grpc::Status(grpc::StatusCode::DEADLINE_EXCEEDED,
                        "the request deadline leaves no time to plan");
  }
  plan.cancelled = [context] { return context->IsCancelled(); };
  auto route = planner::RoadmapPlanner::supports(*kind)
                   ? roadmapFor(absl::StrCat(request->snapshot(), "@", snapshot->version()), cost,
                                *kind, std::move(*field))
                         ->plan(plan)
                   : planner::planRoute(*field, plan);
  if (!route.ok()) return toGrpc(route.status());

  routeToProto(*route, snapshot->frame(), snapshot->version(), response);
  return grpc::Status::OK;
}

std::shared_ptr<planner::RoadmapPlanner> TerrainAdvisorService::roadmapFor(
    const std::string& map_key, const planner::CostOptions& cost, planner::PlannerKind kind,
    planner::CostField field) {
  const std::string key =
      absl::StrCat(map_key, "/", cost.risk_weight, "/", static_cast<int>(cost.unknown_cells), "/",
                   cost.cvar_alpha, "/", static_cast<int>(kind));
  std::lock_guard lock(roadmaps_mutex_);
  // Roadmaps of older map versions are of no further use: a plan never mixes versions.
  for (auto it = roadmaps_.begin(); it != roadmaps_.end();) {
    it = it->first.rfind(absl::StrCat(map_key, "/"), 0) == 0 ? std::next(it) : roadmaps_.erase(it);
  }
  auto& slot = roadmaps_[key];
  if (!slot) {
    slot = std::make_shared<planner::RoadmapPlanner>(
        std::make_shared<const planner::CostField>(std::move(field)), kind);
  }
  return slot;
}

grpc::Status TerrainAdvisorService::GetServerInfo(grpc::ServerContext*,
                                                  const v1::GetServerInfoRequest*,
                                                  v1::ServerInfo* response) {
  response->set_version(kVersion);
  const auto& info = bundle_->info();
  auto* m = response->mutable_model();
  m->set_model_id(info.model_id);
  m->set_architecture(info.spec.architecture);
  m->set_uq_method(info.spec.uq_method);
  for (const auto& c : info.class_names) m->add_class_names(c);
  for (const auto& c : info.input_channels) m->add_input_channels(c);
  m->set_sample_rate_hz(info.sample_rate_hz);
  m->set_window_samples(static_cast<std::uint32_t>(info.windows.window_samples));
  m->set_step_samples(static_cast<std::uint32_t>(info.windows.step_samples));
  m->set_subsample_stride(static_cast<std::uint32_t>(info.windows.stride));
  m->set_mc_samples(static_cast<std::uint32_t>(info.spec.mc_samples));
  m->set_wheel_count(static_cast<std::uint32_t>(inputs_.wheels));
  for (const auto& [k, v] : info.metrics) (*m->mutable_metrics())[k] = v;
  const auto snapshot = map_->snapshot();
  auto* map = response->mutable_map();
  map->set_frame_name(snapshot->frame().name());
  map->set_crs_wkt(snapshot->frame().wkt());
  setGeometry(snapshot->geometry(), map->mutable_geometry());
  map->set_version(snapshot->version());
  map->set_observed_cells(snapshot->observedCells());
  for (const auto& c : snapshot->catalogue().classes()) {
    auto* tc = map->add_classes();
    tc->set_name(c.name);
    tc->set_cost(c.cost);
    tc->set_lethal(c.lethal);
  }
  return grpc::Status::OK;
}

}  // namespace regolith::server

namespace regolith::server {

namespace {
void entryToProto(const mapping::SnapshotEntry& e, v1::SnapshotInfo* out) {
  out->set_name(e.name);
  out->set_map_version(e.map_version);
  out->set_observed_cells(e.observed_cells);
  out->set_size_bytes(e.bytes);
  out->set_saved_unix_ms(e.saved_unix_ms);
}
}  // namespace

grpc::Status TerrainAdvisorService::SaveSnapshot(grpc::ServerContext*,
                                                 const v1::SaveSnapshotRequest* request,
                                                 v1::SnapshotInfo* response) {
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

grpc::Status TerrainAdvisorService::ListSnapshots(grpc::ServerContext*,
                                                  const v1::ListSnapshotsRequest*,
                                                  v1::ListSnapshotsResponse* response) {
  if (!snapshots_) return grpc::Status::OK;
  auto entries = snapshots_->list();
  if (!entries.ok()) return toGrpc(entries.status());
  for (const auto& e : *entries) entryToProto(e, response->add_snapshots());
  return grpc::Status::OK;
}

}  // namespace regolith::server
