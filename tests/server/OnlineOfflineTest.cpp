// One log, two pipelines: streamed through the server's TelemetrySession and WindowBatcher as a
// rover would send it, and loaded offline as training and evaluation load it (DatasetSpec ->
// loadDataset -> slidingWindows -> gatherWindows). Every window training would see must come
// out of the stream with the same samples and the same estimate, bit for bit.

#include <gtest/gtest.h>
#include <unistd.h>

#include <cstring>
#include <filesystem>
#include <future>
#include <map>

#include "regolith/api/Telemetry.h"
#include "regolith/classifier/DatasetLoader.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/Windowing.h"
#include "regolith/server/TelemetrySession.h"
#include "regolith/server/WindowBatcher.h"
#include "regolith/sim/Rover.h"
#include "regolith/telemetry/LabelledCsv.h"

namespace regolith::server {
namespace {

namespace fs = std::filesystem;

// A small network over all 18 telemetry channels; two calls give identical models (weights and
// the MC-dropout mask generator), one for each pipeline.
std::shared_ptr<const ActiveModel> smallModel(const classifier::DatasetSpec& spec) {
  classifier::BundleInfo info;
  info.model_id = "online-offline";
  info.class_names = {"rock", "sand"};
  info.input_channels = telemetry::ChannelLayout(true, 4).names();
  info.sample_rate_hz = spec.rate_hz;
  info.windows = {50, 20, 1};
  info.normalizer =
      classifier::Normalizer(std::vector<float>(18, 0.1f), std::vector<float>(18, 2.f));
  info.spec.filters = {6};
  info.spec.kernels = {5};
  info.spec.pool = 2;
  info.idle = spec.idle;
  auto net = classifier::TerrainClassifier::create(info.spec, 18, 50, 2, 7);
  EXPECT_TRUE(net.ok()) << net.status();
  auto m = std::make_shared<ActiveModel>();
  m->name = info.model_id;
  m->inputs = *ModelInputs::fromBundle(info);
  m->bundle = std::make_shared<const classifier::ModelBundle>(std::move(info), std::move(*net));
  return m;
}

struct StreamedWindow {
  std::int64_t start_ns = 0;
  bool idle = false;
  std::vector<float> raw;
  ClassifiedWindow estimate;
};

TEST(OnlineOffline, AStreamedLogGivesTheWindowsAndEstimatesTrainingSees) {
  auto site = sim::Site::generate([] {
    sim::SiteOptions o;
    o.width_m = o.height_m = 60;
    return o;
  }());
  ASSERT_TRUE(site.ok());
  sim::RoverOptions ro;
  ro.stop_probability = 1;  // a stop at every waypoint: idle runs for the loader to cut
  ro.seed = 3;
  const auto log = sim::simulateTraverse(*site, {{-20, -20}, {10, -20}, {10, 5}, {-15, 5}}, ro);

  const fs::path dir =
      fs::temp_directory_path() / ("regolith_online_offline_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  const std::vector<std::string> classes = {"rock", "sand"};
  ASSERT_TRUE(telemetry::writeLabelledCsv((dir / "log.csv").string(), log, classes).ok());

  // Offline: the dataset path training and evaluation use.
  const auto spec = classifier::simulatorSpec(dir.string(), classes, 4, ro.rate_hz);
  auto dataset = classifier::loadDataset(spec);
  ASSERT_TRUE(dataset.ok()) << dataset.status();
  ASSERT_GT(dataset->report.idle_trimmed_s, 2.0) << "the log should hold stops to trim";
  ASSERT_GT(dataset->recordings.size(), 2u);

  const auto offline_model = smallModel(spec);
  const auto online_model = smallModel(spec);
  const auto& windows = offline_model->bundle->info().windows;
  std::map<std::int64_t, std::vector<float>> offline;           // window start [ns] -> samples
  std::vector<std::pair<std::int64_t, std::int64_t>> segments;  // kept [first, last] sample times
  for (std::size_t r = 0; r < dataset->recordings.size(); ++r) {
    const auto& seg = dataset->recordings[r];
    segments.emplace_back(seg.time_ns.front(), seg.time_ns.back());
    auto rows = seg.columnIndices(offline_model->bundle->info().input_channels);
    ASSERT_TRUE(rows.ok());
    const auto refs = classifier::slidingWindows(seg, r, windows, 0, seg.sampleCount());
    const auto batch = classifier::gatherWindows(dataset->recordings, refs, *rows, windows);
    for (int i = 0; i < batch.count; ++i) {
      const float* w = batch.window_data(i);
      offline[seg.time_ns[refs[i].start]].assign(w, w + batch.channels * batch.window);
    }
  }
  ASSERT_GT(offline.size(), 100u);

  // Online: the client's chunks through the server's session and batcher, one window per
  // forward pass so that both pipelines draw the same MC-dropout masks in the same order.
  auto chunks = api::chunksFromRecording(log, "rover-1", 4, 37);
  ASSERT_TRUE(chunks.ok()) << chunks.status();
  // The real (in-memory) map behind the batcher, as the service has it.
  auto map = std::make_shared<mapping::TerrainMap>(site->geometry(), site->frame(),
                                                   mapping::ClassCatalogue::rockAndSand());
  auto durable = mapping::DurableMap::open(map, {});
  ASSERT_TRUE(durable.ok()) << durable.status();
  WindowBatcher batcher({1, 1, 64}, std::move(*durable), nullptr);
  TelemetrySession session("site");
  std::vector<StreamedWindow> streamed;
  for (const auto& chunk : *chunks) {
    auto cut = session.ingest(chunk, online_model);
    ASSERT_TRUE(cut.ok()) << cut.status();
    for (auto& c : *cut) {
      StreamedWindow s;
      s.start_ns = static_cast<std::int64_t>(c.estimate.span().start_ns());
      s.idle = c.idle;
      s.raw = c.window.raw;
      if (!c.idle) {
        std::promise<absl::StatusOr<ClassifiedWindow>> done;
        auto result = done.get_future();
        batcher.enqueue(std::move(c.window), [&done](absl::StatusOr<ClassifiedWindow> r) {
          done.set_value(std::move(r));
        });
        auto classified = result.get();
        ASSERT_TRUE(classified.ok()) << classified.status();
        s.estimate = std::move(*classified);
      }
      streamed.push_back(std::move(s));
    }
  }

  // The offline estimate of each streamed window, predicted in the stream's order (the masks
  // follow the calls), from the offline samples wherever training has the window.
  const auto trimmed_or_mixed = [&](std::int64_t start_ns) {
    const auto first = std::lower_bound(log.time_ns.begin(), log.time_ns.end(), start_ns);
    const auto i0 = first - log.time_ns.begin();
    const auto i1 = i0 + windows.span();
    for (auto i = i0; i < i1; ++i) {
      if (log.labels[i] != log.labels[i0]) return true;
      const auto t = log.time_ns[i];
      const bool kept = std::any_of(segments.begin(), segments.end(),
                                    [t](const auto& s) { return t >= s.first && t <= s.second; });
      if (!kept) return true;
    }
    return false;
  };
  std::size_t matched = 0, idle = 0;
  for (const auto& s : streamed) {
    const auto it = offline.find(s.start_ns);
    if (s.idle) {
      ++idle;
      EXPECT_EQ(it, offline.end()) << "training has the idle window at " << s.start_ns;
      continue;
    }
    const std::vector<float>& samples = it != offline.end() ? it->second : s.raw;
    auto p = offline_model->bundle->predictRaw(samples.data(), 1);
    ASSERT_TRUE(p.ok());
    if (it == offline.end()) {
      // The stream may cut a window training cannot have: across a label change, or ending in
      // the first second of a stop, before a causal rule can know it is one.
      EXPECT_TRUE(trimmed_or_mixed(s.start_ns)) << "window at " << s.start_ns;
      continue;
    }
    ++matched;
    ASSERT_EQ(s.raw.size(), samples.size());
    EXPECT_EQ(std::memcmp(s.raw.data(), samples.data(), samples.size() * sizeof(float)), 0)
        << "window at " << s.start_ns;
    for (int k = 0; k < 2; ++k)
      EXPECT_EQ(s.estimate.probabilities[k], p->mean_probabilities(0, k)) << s.start_ns;
    EXPECT_EQ(s.estimate.predictive_entropy, p->predictive_entropy[0]);
    EXPECT_EQ(s.estimate.mutual_information, p->mutual_information[0]);
    EXPECT_EQ(s.estimate.expected_entropy, p->expected_entropy[0]);
  }
  EXPECT_EQ(matched, offline.size()) << "every training window comes out of the stream";
  EXPECT_GT(idle, 0u);
  fs::remove_all(dir);
}

}  // namespace
}  // namespace regolith::server
