// The server's telemetry handling: a stream of TelemetryChunk messages (each length-prefixed
// by one little-endian uint16 in the input) through a TelemetrySession of the fused 18-channel
// model, as StreamTelemetry feeds it. Anything may be refused; nothing may crash, hang or grow
// without bound.
#include <cstdint>
#include <cstring>
#include <memory>

#include <google/protobuf/stubs/logging.h>

#include "regolith/telemetry/ChannelLayout.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/server/ModelRegistry.h"
#include "regolith/server/TelemetrySession.h"

namespace {

std::shared_ptr<const regolith::server::ActiveModel> model() {
  using namespace regolith;
  static const auto active = [] {
    classifier::BundleInfo info;
    info.model_id = "fuzz";
    info.class_names = {"rock", "sand"};
    info.input_channels = telemetry::ChannelLayout::imuNames();
    for (const auto& c : telemetry::ChannelLayout::wheelNames(4)) info.input_channels.push_back(c);
    info.windows.window_samples = 40;
    info.windows.step_samples = 10;
    info.normalizer =
        classifier::Normalizer(std::vector<float>(18, 0.f), std::vector<float>(18, 1.f));
    info.spec.filters = {4};
    info.spec.kernels = {3};
    info.spec.pool = 2;
    auto net = classifier::TerrainClassifier::create(info.spec, 18, 40, 2, 1);
    auto m = std::make_shared<server::ActiveModel>();
    m->name = "fuzz";
    m->bundle = std::make_shared<const classifier::ModelBundle>(info, std::move(*net));
    m->inputs = *server::ModelInputs::fromBundle(info);
    return std::shared_ptr<const server::ActiveModel>(m);
  }();
  return active;
}

}  // namespace

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  // Protobuf logs every string field with invalid UTF-8; parsing fails either way.
  static const bool quiet = [] {
    google::protobuf::SetLogHandler(nullptr);
    return true;
  }();
  (void)quiet;
  regolith::server::TelemetrySession session("site");
  std::size_t windows = 0;
  while (size >= 2) {
    const std::size_t n = std::min<std::size_t>(size - 2, data[0] | (data[1] << 8));
    regolith::v1::TelemetryChunk chunk;
    if (chunk.ParseFromArray(data + 2, static_cast<int>(n))) {
      auto cut = session.ingest(chunk, model());
      if (!cut.ok()) break;  // the stream would end here
      windows += cut->size();
      for (const auto& c : *cut) {
        if (c.window.raw.size() != 18u * 40u) __builtin_trap();
      }
    }
    data += 2 + n;
    size -= 2 + n;
  }
  return windows > (1u << 30) ? 1 : 0;
}
