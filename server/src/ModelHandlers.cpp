// The models (GetServerInfo, ListModels, LoadModel) and the server's metrics.
#include "absl/strings/str_cat.h"
#include "regolith/Version.h"
#include "regolith/api/Conversions.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace regolith::server {

grpc::Status TerrainAdvisorService::GetServerInfo(grpc::ServerContext* context,
                                                  const v1::GetServerInfoRequest*,
                                                  v1::ServerInfo* response) {
  if (auto who = admit(*context, Rpc::kGetServerInfo); !who.ok()) return toGrpc(who.status());
  response->set_version(REGOLITH_VERSION);
  const auto model = models_->active();
  api::modelToProto(model->name, model->bundle->info(), model->generation,
                    response->mutable_model());
  response->mutable_model()->set_inference_precision(
      model->bundle->classifier().inferencePrecision());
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
    api::modelToProto(e.name, e.info, e.active ? active->generation : 0, response->add_models());
  }
  response->set_active(active->name);
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::LoadModel(grpc::ServerContext* context,
                                              const v1::LoadModelRequest* request,
                                              v1::ModelInfo* response) {
  if (auto who = admit(*context, Rpc::kLoadModel); !who.ok()) return toGrpc(who.status());
  const auto before = models_->active();
  auto loaded = models_->activate(request->name(), request->novelty_false_alarm());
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
       {"inference_precision", model.bundle->classifier().inferencePrecision()},
       {"novelty_false_alarm", model.bundle->info().novelty
                                   ? nlohmann::json(model.bundle->info().novelty->false_alarm)
                                   : nlohmann::json()},
       {"generation", model.generation}});
  api::modelToProto(model.name, model.bundle->info(), model.generation, response);
  response->set_inference_precision(model.bundle->classifier().inferencePrecision());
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
