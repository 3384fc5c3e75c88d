// The map and planning request handlers, called in-process on a small live map with evidence:
// the first input byte picks GetMap, GetMapTile, PlanPath or PlanRoutes, the rest is parsed as
// that request. Anything may be refused; nothing may crash or hang, an answer's size must stay
// within the service's limits, and every refusal must carry a message.
#include <google/protobuf/stubs/logging.h>
#include <grpcpp/grpcpp.h>

#include <cstdint>
#include <filesystem>
#include <memory>

#include "../tests/ScratchDir.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/server/TerrainAdvisorService.h"
#include "regolith/telemetry/ChannelLayout.h"

namespace {
using namespace regolith;

constexpr std::uint64_t kMaxValues = 1 << 16;

server::TerrainAdvisorService& service() {
  static server::TerrainAdvisorService* s = [] {
    google::protobuf::SetLogHandler(nullptr);
    classifier::BundleInfo info;
    info.model_id = "fuzz";
    info.class_names = {"rock", "sand"};
    info.input_channels = telemetry::ChannelLayout::imuNames();
    info.windows.window_samples = 20;
    info.windows.step_samples = 10;
    info.normalizer =
        classifier::Normalizer(std::vector<float>(6, 0.f), std::vector<float>(6, 1.f));
    info.spec.filters = {4};
    info.spec.kernels = {3};
    info.spec.pool = 2;
    auto net = classifier::TerrainClassifier::create(info.spec, 6, 20, 2, 1);
    static const regolith::testing::ScratchDir dir("regolith-fuzz-requests");
    if (!classifier::ModelBundle(info, std::move(*net)).save(dir.path().string()).ok())
      __builtin_trap();
    auto models = std::make_shared<server::ModelRegistry>("", info.class_names);
    if (!models->activatePath(dir.path().string()).ok()) __builtin_trap();
    mapping::GridGeometry grid;
    grid.origin_m = {-30, -30};
    grid.resolution_m = 0.5;
    grid.rows = grid.columns = 120;
    auto frame = mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 18.4, 77.4);
    auto map = std::make_shared<mapping::TerrainMap>(grid, std::move(*frame),
                                                     mapping::ClassCatalogue::rockAndSand());
    for (int i = 0; i < 40; ++i) {  // a track of evidence, half rock, half sand
      mapping::TerrainObservation o;
      o.track_m = {{-20.0 + i, 0, 0}, {-19.5 + i, 0.5, 0}};
      o.probabilities = i < 20 ? std::vector<float>{0.9f, 0.1f} : std::vector<float>{0.2f, 0.8f};
      o.end_time_ns = i * 1'000'000'000LL;
      (void)map->fuse(o);
    }
    server::ServiceOptions options;
    options.default_plan_seconds = 0.02;
    options.max_plan_seconds = 0.05;
    options.max_region_cells = 1 << 14;
    options.max_response_values = kMaxValues;
    auto created = server::TerrainAdvisorService::create(
        models, std::move(*mapping::DurableMap::open(map, {})), nullptr, options);
    if (!created.ok()) __builtin_trap();
    return created->release();
  }();
  return *s;
}

void checkRefusal(const grpc::Status& s) {
  if (!s.ok() && s.error_message().empty()) __builtin_trap();  // a refusal says why
  if (s.error_code() == grpc::StatusCode::UNKNOWN) __builtin_trap();
}

void checkMap(const grpc::Status& s, const v1::GetMapResponse& r) {
  checkRefusal(s);
  if (!s.ok()) return;
  const std::uint64_t cells = std::uint64_t{r.geometry().rows()} * r.geometry().columns();
  std::uint64_t values = 0;
  for (const auto& l : r.layers()) {
    if (static_cast<std::uint64_t>(l.values_size()) != cells) __builtin_trap();
    values += l.values_size();
  }
  if (values > kMaxValues) __builtin_trap();
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  if (size < 1) return 0;
  auto& svc = service();
  const int which = data[0] % 4;
  const void* body = data + 1;
  const int n = static_cast<int>(size - 1);
  grpc::ServerContext context;
  switch (which) {
    case 0: {
      v1::GetMapRequest request;
      if (!request.ParseFromArray(body, n)) return 0;
      v1::GetMapResponse response;
      checkMap(svc.GetMap(&context, &request, &response), response);
      break;
    }
    case 1: {
      v1::GetMapTileRequest request;
      if (!request.ParseFromArray(body, n)) return 0;
      v1::GetMapResponse response;
      checkMap(svc.GetMapTile(&context, &request, &response), response);
      break;
    }
    case 2: {
      v1::PlanPathRequest request;
      if (!request.ParseFromArray(body, n)) return 0;
      v1::PlanPathResponse response;
      checkRefusal(svc.PlanPath(&context, &request, &response));
      break;
    }
    case 3: {
      v1::PlanRoutesRequest request;
      if (!request.ParseFromArray(body, n)) return 0;
      v1::PlanRoutesResponse response;
      checkRefusal(svc.PlanRoutes(&context, &request, &response));
      break;
    }
  }
  return 0;
}
