#include "regolith/server/TerrainAdvisorService.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <fstream>
#include <random>

#include "TelemetryStream.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/Version.h"
#include "regolith/api/Conversions.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/TerrainOctree.h"
#include "regolith/planner/RoutePlanner.h"

namespace regolith::server {
namespace {

// The cache key of one version of a map: the snapshot's name (empty: live) and version.
std::string mapKey(const std::string& snapshot_name, const mapping::MapSnapshot& snapshot) {
  return absl::StrCat(snapshot_name, "@", snapshot.version());
}

}  // namespace

namespace {

constexpr std::size_t kFileChunkBytes = 1 << 20;  // well under gRPC's 4 MiB default

}  // namespace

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
      log_(std::move(log)) {
  batcher_ = std::make_unique<WindowBatcher>(
      options_.batcher,
      [this](std::vector<mapping::MapStore::Entry>& entries) {
        return durable_->fuseBatch(entries);
      },
      &metrics_);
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

namespace {

// A stream refused before it starts: finishes at once with the reason.
class RefusedStream final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  explicit RefusedStream(const absl::Status& status) { Finish(toGrpc(status)); }
  void OnDone() override { delete this; }
};

}  // namespace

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

grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer>* TerrainAdvisorService::StreamTelemetry(
    grpc::CallbackServerContext* context) {
  auto who = admit(*context, Rpc::kStreamTelemetry);
  if (!who.ok()) return new RefusedStream(who.status());
  if (metrics_.activeStreams() >= static_cast<std::uint64_t>(options_.max_streams)) {
    return new RefusedStream(absl::ResourceExhaustedError(absl::StrCat(
        "this server already carries its limit of ", options_.max_streams, " streams")));
  }
  Principal* principal = *who;
  if (principal) {
    const int open = principal->open_streams.fetch_add(1);
    if (principal->max_streams > 0 && open >= principal->max_streams) {
      --principal->open_streams;
      return new RefusedStream(absl::ResourceExhaustedError(
          absl::StrCat("token '", principal->name, "' already has its limit of ",
                       principal->max_streams, " open streams")));
    }
  }
  const FootprintModel footprint{map_->geometry().resolution_m, map_->options().footprint_radius_m};
  return new TelemetryStream(
      context, {models_.get(), batcher_.get(), &metrics_, log_.get(), map_->frame().name(),
                principal, options_.stream, footprint});
}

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
        auto field = costFieldFor(mapKey(request->snapshot(), *snapshot), snapshot, *cost);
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

grpc::Status TerrainAdvisorService::PlanPath(grpc::ServerContext* context,
                                             const v1::PlanPathRequest* request,
                                             v1::PlanPathResponse* response) {
  if (auto who = admit(*context, Rpc::kPlanPath); !who.ok()) return toGrpc(who.status());
  auto source = mapFor(request->snapshot());
  if (!source.ok()) return toGrpc(source.status());
  return planOn(context, *request, *source, 1.0, response);
}

grpc::Status TerrainAdvisorService::PlanRoutes(grpc::ServerContext* context,
                                               const v1::PlanRoutesRequest* request,
                                               v1::PlanRoutesResponse* response) {
  if (auto who = admit(*context, Rpc::kPlanRoutes); !who.ok()) return toGrpc(who.status());
  const int n = request->risk_weights_size();
  if (n < 1 || n > 16) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("risk_weights: 1 to 16 values, got ", n));
  }
  const double per_route = request->base().time_budget_s() > 0 ? request->base().time_budget_s()
                                                               : options_.default_plan_seconds;
  if (n * per_route > options_.max_plan_seconds) {
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat(n, " routes x ", per_route, " s is over this server's limit of ",
                     options_.max_plan_seconds, " s of planning per request"));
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
  const auto started = std::chrono::steady_clock::now();
  const v1::PlanPathRequest* request = &req;
  auto kind = api::plannerOf(request->planner());
  if (!kind.ok()) return toGrpc(kind.status());
  if (!(request->time_budget_s() >= 0)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("time_budget_s must be > 0, got ", request->time_budget_s()));
  }
  if (request->time_budget_s() > options_.max_plan_seconds) {
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("time_budget_s: ", request->time_budget_s(),
                     " s is over this server's limit of ", options_.max_plan_seconds, " s"));
  }
  auto pricing = api::costOptionsOf(*request);
  if (!pricing.ok()) return toGrpc(pricing.status());
  const planner::CostOptions& cost = *pricing;
  const std::string map_key = mapKey(request->snapshot(), *snapshot);
  auto field = costFieldFor(map_key, snapshot, cost);
  if (!field.ok()) return toGrpc(field.status());

  planner::PlanRequest plan;
  plan.start = {request->start().x_m(), request->start().y_m()};
  plan.goal = {request->goal().x_m(), request->goal().y_m()};
  plan.planner = *kind;
  plan.time_budget_s =
      request->time_budget_s() > 0 ? request->time_budget_s() : options_.default_plan_seconds;
  // The budget covers the whole call: building the cost field (on a cache miss) spent part of
  // it. When that took nearly all, the planner still gets a twentieth, so a first query on a
  // large map answers a little late rather than not at all.
  const double spent =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  plan.time_budget_s = std::max(plan.time_budget_s - spent, 0.05 * plan.time_budget_s);
  // The client's deadline caps the budget, leaving a little time to answer.
  const auto remaining =
      std::chrono::duration<double>(context->deadline() - std::chrono::system_clock::now()).count();
  if (remaining * share < plan.time_budget_s) plan.time_budget_s = remaining * share * 0.9;
  if (plan.time_budget_s <= 0) {
    return grpc::Status(
        grpc::StatusCode::DEADLINE_EXCEEDED,
        absl::StrCat(planner::plannerName(*kind), ": the request deadline leaves no time to plan"));
  }
  plan.cancelled = [context] { return context->IsCancelled(); };
  auto route = planner::RoadmapPlanner::supports(*kind)
                   ? roadmapFor(map_key, cost, *kind, *field)->plan(plan)
                   : planner::planRoute(**field, plan);
  if (!route.ok()) return toGrpc(route.status());

  api::routeToProto(*route, snapshot->frame(), snapshot->version(), response);
  metrics_.planned();
  return grpc::Status::OK;
}

namespace {

std::string costKey(const std::string& map_key, const planner::CostOptions& cost) {
  // %a: exact, so two risk weights that print alike under %g never share a field.
  return absl::StrFormat("%s/%a/%d/%a/%d/%a", map_key, cost.risk_weight,
                         static_cast<int>(cost.unknown_cells), cost.cvar_alpha,
                         static_cast<int>(cost.novel_cells), cost.novelty_share);
}

constexpr std::size_t kMaxCachedFields = 8;

}  // namespace

absl::StatusOr<std::shared_ptr<const planner::CostField>> TerrainAdvisorService::costFieldFor(
    const std::string& map_key, const std::shared_ptr<const mapping::MapSnapshot>& snapshot,
    const planner::CostOptions& cost) {
  const std::string key = costKey(map_key, cost);
  {
    std::lock_guard lock(fields_mutex_);
    if (auto it = fields_.find(key); it != fields_.end()) return it->second;
  }
  // Built outside the lock: other queries go on meanwhile (two may build the same one).
  auto built = planner::CostField::build(snapshot, cost);
  if (!built.ok()) return built.status();
  auto field = std::make_shared<const planner::CostField>(std::move(*built));
  std::lock_guard lock(fields_mutex_);
  // Fields of another version of this map will not be asked for again.
  const std::string name = map_key.substr(0, map_key.rfind('@') + 1);
  for (auto it = fields_.begin(); it != fields_.end();) {
    const bool same_map = it->first.rfind(name, 0) == 0;
    const bool same_version = it->first.rfind(map_key + "/", 0) == 0;
    it = same_map && !same_version ? fields_.erase(it) : std::next(it);
  }
  if (fields_.size() >= kMaxCachedFields) fields_.erase(fields_.begin());
  fields_[key] = field;
  return field;
}

std::shared_ptr<planner::RoadmapPlanner> TerrainAdvisorService::roadmapFor(
    const std::string& map_key, const planner::CostOptions& cost, planner::PlannerKind kind,
    std::shared_ptr<const planner::CostField> field) {
  const std::string key = absl::StrCat(costKey(map_key, cost), "/", static_cast<int>(kind));
  std::lock_guard lock(roadmaps_mutex_);
  // Roadmaps of older map versions are of no further use: a plan never mixes versions.
  for (auto it = roadmaps_.begin(); it != roadmaps_.end();) {
    it = it->first.rfind(absl::StrCat(map_key, "/"), 0) == 0 ? std::next(it) : roadmaps_.erase(it);
  }
  auto& slot = roadmaps_[key];
  if (!slot) slot = std::make_shared<planner::RoadmapPlanner>(std::move(field), kind);
  return slot;
}

namespace {

void modelToProto(const std::string& name, const classifier::BundleInfo& info,
                  std::uint64_t generation, v1::ModelInfo* m) {
  m->set_name(name);
  m->set_generation(generation);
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
  if (auto inputs = ModelInputs::fromBundle(info); inputs.ok())
    m->set_wheel_count(static_cast<std::uint32_t>(inputs->layout.wheels()));
  for (const auto& c : info.idle.speed_channels) m->add_idle_speed_channels(c);
  if (!info.idle.speed_channels.empty()) {
    m->set_idle_threshold(info.idle.threshold);
    m->set_idle_min_seconds(info.idle.min_seconds);
  }
  for (const auto& [k, v] : info.metrics) (*m->mutable_metrics())[k] = v;
  if (info.novelty) {
    m->set_has_novelty_threshold(true);
    m->set_novelty_uses_density(info.novelty->density.has_value());
    m->set_novelty_threshold_nats(info.novelty->entropyThresholdNats().value_or(0));
  }
}

}  // namespace

grpc::Status TerrainAdvisorService::GetServerInfo(grpc::ServerContext* context,
                                                  const v1::GetServerInfoRequest*,
                                                  v1::ServerInfo* response) {
  if (auto who = admit(*context, Rpc::kGetServerInfo); !who.ok()) return toGrpc(who.status());
  response->set_version(REGOLITH_VERSION);
  const auto model = models_->active();
  modelToProto(model->name, model->bundle->info(), model->generation, response->mutable_model());
  const auto snapshot = map_->snapshot();
  auto* map = response->mutable_map();
  map->set_frame_name(snapshot->frame().name());
  map->set_crs_wkt(snapshot->frame().wkt());
  api::setGeometry(snapshot->geometry(), map->mutable_geometry());
  map->set_version(snapshot->version());
  map->set_observed_cells(snapshot->observedCells());
  map->set_durable(durable_->durable());
  for (const auto& c : snapshot->catalogue().classes()) {
    auto* tc = map->add_classes();
    tc->set_name(c.name);
    tc->set_cost(c.cost);
    tc->set_lethal(c.lethal);
  }
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::ListModels(grpc::ServerContext* context,
                                               const v1::ListModelsRequest*,
                                               v1::ListModelsResponse* response) {
  if (auto who = admit(*context, Rpc::kListModels); !who.ok()) return toGrpc(who.status());
  auto entries = models_->list();
  if (!entries.ok()) return toGrpc(entries.status());
  const auto active = models_->active();
  for (const auto& e : *entries) {
    modelToProto(e.name, e.info, e.active ? active->generation : 0, response->add_models());
  }
  response->set_active(active->name);
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::LoadModel(grpc::ServerContext* context,
                                              const v1::LoadModelRequest* request,
                                              v1::ModelInfo* response) {
  if (auto who = admit(*context, Rpc::kLoadModel); !who.ok()) return toGrpc(who.status());
  const auto before = models_->active();
  auto loaded = models_->activate(request->name());
  if (!loaded.ok()) {
    log(LogLevel::kWarning, "model_load_failed",
        {{"name", request->name()}, {"message", std::string(loaded.status().message())}});
    return toGrpc(loaded.status());
  }
  metrics_.modelSwitched();
  const auto& model = **loaded;
  log(LogLevel::kInfo, "model_loaded",
      {{"name", model.name},
       {"model_id", model.bundle->info().model_id},
       {"previous", before->name},
       {"generation", model.generation}});
  modelToProto(model.name, model.bundle->info(), model.generation, response);
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::GetMetrics(grpc::ServerContext* context,
                                               const v1::GetMetricsRequest*,
                                               v1::ServerMetrics* response) {
  if (auto who = admit(*context, Rpc::kGetMetrics); !who.ok()) return toGrpc(who.status());
  const auto m = metrics_.snapshot();
  response->set_uptime_s(m.uptime_s);
  response->set_active_streams(m.active_streams);
  response->set_streams_total(m.streams_total);
  response->set_streams_failed(m.streams_failed);
  response->set_windows_total(m.windows_total);
  response->set_estimates_fused(m.estimates_fused);
  response->set_samples_total(m.samples_total);
  response->set_windows_per_s(m.windows_per_s);
  response->set_samples_per_s(m.samples_per_s);
  response->set_latency_p50_ms(m.latency_p50_ms);
  response->set_latency_p90_ms(m.latency_p90_ms);
  response->set_latency_p99_ms(m.latency_p99_ms);
  response->set_latency_max_ms(m.latency_max_ms);
  response->set_inference_queue_depth(batcher_->queued());
  response->set_inference_queue_capacity(
      static_cast<std::uint64_t>(batcher_->options().max_queued_windows));
  response->set_queue_full_waits(m.queue_full_waits);
  response->set_batches_total(m.batches_total);
  response->set_mean_batch_windows(m.mean_batch_windows);
  response->set_inference_threads(static_cast<std::uint32_t>(batcher_->options().threads));
  const auto snapshot = map_->snapshot();
  response->set_map_version(snapshot->version());
  response->set_observed_cells(snapshot->observedCells());
  response->set_map_bytes(map_->storageBytes());
  response->set_plans_total(m.plans_total);
  response->set_exports_total(m.exports_total);
  response->set_model_switches(m.model_switches);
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
