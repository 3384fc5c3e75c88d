// End to end at fleet scale: concurrent streams, hot model switches, map watching and reset,
// a slow consumer, metrics and the YAML config, against a real server with a model library.
#include <gtest/gtest.h>

#include <atomic>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <future>
#include <thread>

#include "E2eSupport.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/mapping/MapStore.h"
#include "regolith/sim/Rover.h"

namespace regolith {
namespace {
namespace fs = std::filesystem;

class Fleet : public e2e::ServerSuite<Fleet> {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(e2e::freshDir("fleet"));
    const std::string model_a = (*dir_ / "models" / "cnn-a").string();
    ASSERT_TRUE(e2e::trainSmallModel(*dir_, model_a).ok());
    // A second bundle: the same network under another id, so a switch is visible in estimates.
    auto b = classifier::ModelBundle::load(model_a);
    ASSERT_TRUE(b.ok()) << b.status();
    b->mutableInfo().model_id = "model-b";
    ASSERT_TRUE(b->save((*dir_ / "models" / "cnn-b").string()).ok());

    mission_ = new telemetry::Recording(e2e::missionLog());
    startServer(serverArgs(/*with_data_dir=*/true));
  }

  static std::vector<std::string> serverArgs(bool with_data_dir) {
    std::vector<std::string> args = {"--model-dir",  (*dir_ / "models").string(),
                                     "--model",      "cnn-a",
                                     "--map-origin", "-30,-30",
                                     "--map-size",   "60,60",
                                     "--log-format", "json"};
    if (with_data_dir) args.insert(args.end(), {"--data-dir", (*dir_ / "data").string()});
    return args;
  }

  void SetUp() override {
    ASSERT_NE(server_, nullptr);
    client_ = std::make_unique<clients::RegolithClient>(server_->address());
    ASSERT_TRUE(client_->waitReady(10).ok());
  }

  // The mission `repeats` times over, each copy later in time, as one long traverse.
  static std::vector<v1::TelemetryChunk> chunks(const std::string& rover, int repeats = 1) {
    telemetry::Recording r = *mission_;
    const auto n = mission_->sampleCount();
    const std::int64_t span = mission_->time_ns.back() - mission_->time_ns.front() + 10'000'000;
    r.values.resize(mission_->values.rows(), n * repeats);
    r.time_ns.clear();
    r.labels.clear();
    for (int k = 0; k < repeats; ++k) {
      r.values.middleCols(k * n, n) = mission_->values;
      for (Eigen::Index i = 0; i < n; ++i) r.time_ns.push_back(mission_->time_ns[i] + k * span);
      r.labels.insert(r.labels.end(), mission_->labels.begin(), mission_->labels.end());
    }
    return *api::chunksFromRecording(r, rover, 4, 50);
  }

  std::unique_ptr<clients::RegolithClient> client_;
};

TEST_F(Fleet, ConcurrentStreamsGetTheirOwnOrderedEstimatesInSharedBatches) {
  auto reference = client_->stream(chunks("reference"));
  ASSERT_TRUE(reference.ok()) << reference.status();
  ASSERT_GT(reference->size(), 5u);
  auto before = client_->metrics();
  ASSERT_TRUE(before.ok());

  constexpr int kRovers = 6;
  std::vector<absl::StatusOr<std::vector<v1::TerrainEstimate>>> results(
      kRovers, absl::UnknownError("not run"));
  std::vector<std::thread> threads;
  for (int i = 0; i < kRovers; ++i) {
    threads.emplace_back([&, i] {
      clients::RegolithClient own(server_->address(), /*own_connection=*/true);
      results[i] = own.stream(chunks("rover-" + std::to_string(i)));
    });
  }
  for (auto& t : threads) t.join();
  for (int i = 0; i < kRovers; ++i) {
    ASSERT_TRUE(results[i].ok()) << results[i].status();
    const auto& estimates = *results[i];
    ASSERT_EQ(estimates.size(), reference->size()) << "rover " << i;
    for (std::size_t w = 0; w < estimates.size(); ++w) {
      const auto& e = estimates[w];
      EXPECT_EQ(e.rover_id(), "rover-" + std::to_string(i));
      EXPECT_EQ(e.window_index(), w);
      // The same telemetry cuts the same windows, whichever streams share a batch.
      EXPECT_EQ(e.span().end_ns(), (*reference)[w].span().end_ns());
      EXPECT_EQ(e.idle(), (*reference)[w].idle());
      float sum = 0;
      for (float p : e.class_probabilities()) sum += p;
      EXPECT_NEAR(sum, e.idle() ? 0.0f : 1.0f, 1e-4f);
    }
  }
  auto after = client_->metrics();
  ASSERT_TRUE(after.ok());
  const auto windows = after->windows_total() - before->windows_total();
  const auto batches = after->batches_total() - before->batches_total();
  EXPECT_EQ(windows, kRovers * reference->size());
  EXPECT_LT(batches, windows) << "no batch held windows of more than one stream";
  EXPECT_EQ(after->active_streams(), 0u);
  EXPECT_GT(after->latency_p99_ms(), 0);
  EXPECT_EQ(after->inference_queue_depth(), 0u);
}

TEST_F(Fleet, ModelsAreListedAndSwitchedWhileAStreamRuns) {
  auto models = client_->listModels();
  ASSERT_TRUE(models.ok()) << models.status();
  ASSERT_EQ(models->models_size(), 2);
  EXPECT_EQ(models->active(), "cnn-a");
  EXPECT_EQ(models->models(0).name(), "cnn-a");
  EXPECT_EQ(models->models(1).model_id(), "model-b");
  EXPECT_EQ(client_->loadModel("../models/cnn-b").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(client_->loadModel("no-such-model").status().code(), absl::StatusCode::kNotFound);
  const std::string first_id = models->models(0).model_id();

  // Real time x 40: long enough to switch in the middle.
  std::atomic<bool> switched{false};
  absl::Status switch_status;
  auto estimates = client_->stream(chunks("switcher"), {40.0}, [&](const v1::TerrainEstimate& e) {
    if (e.window_index() == 2 && !switched) {
      switched = true;
      clients::RegolithClient admin(server_->address());
      switch_status = admin.loadModel("cnn-b").status();
    }
  });
  ASSERT_TRUE(estimates.ok()) << estimates.status();
  ASSERT_TRUE(switch_status.ok()) << switch_status;
  // Old model up to the switch, the new one after it, never back; no window lost.
  std::size_t first_b = estimates->size();
  for (std::size_t i = 0; i < estimates->size(); ++i) {
    EXPECT_EQ((*estimates)[i].window_index(), i);
    if ((*estimates)[i].model_id() == "model-b" && first_b == estimates->size()) first_b = i;
    const std::string expected = i >= first_b ? "model-b" : first_id;
    EXPECT_EQ((*estimates)[i].model_id(), expected) << "window " << i;
  }
  EXPECT_GE(first_b, 3u);
  EXPECT_LT(first_b, estimates->size());
  auto info = client_->info();
  ASSERT_TRUE(info.ok());
  EXPECT_EQ(info->model().name(), "cnn-b");
  EXPECT_EQ(info->model().generation(), 2u);
  ASSERT_TRUE(client_->loadModel("cnn-a").ok());
}

TEST_F(Fleet, AWatcherSeesChangedTilesAndTheReset) {
  std::mutex m;
  std::vector<v1::MapUpdate> updates;
  clients::WatchControl control;
  auto watcher = std::async(std::launch::async, [&] {
    clients::RegolithClient own(server_->address());
    v1::WatchMapRequest request;
    request.set_interval_ms(100);
    request.set_tile_size_cells(32);
    request.add_layers(v1::MAP_LAYER_OBSERVATION_COUNT);
    return own.watchMap(
        request,
        [&](const v1::MapUpdate& u) {
          std::lock_guard lock(m);
          updates.push_back(u);
          return true;
        },
        60, &control);
  });
  const auto waitFor = [&](const std::function<bool(const v1::MapUpdate&)>& pred) {
    for (int i = 0; i < 300; ++i) {
      {
        std::lock_guard lock(m);
        for (const auto& u : updates)
          if (pred(u)) return true;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
    return false;
  };
  ASSERT_TRUE(waitFor([](const v1::MapUpdate& u) { return u.initial(); }));
  auto streamed = client_->stream(chunks("watched"));
  ASSERT_TRUE(streamed.ok()) << streamed.status();
  auto info = client_->info();
  ASSERT_TRUE(info.ok());
  const auto version = info->map().version();
  ASSERT_GT(info->map().observed_cells(), 0u);
  // Some update reaches the final version, with tiles holding observed cells.
  ASSERT_TRUE(waitFor([&](const v1::MapUpdate& u) { return u.map_version() == version; }));
  {
    std::lock_guard lock(m);
    int observed = 0;
    for (const auto& u : updates) {
      if (u.initial()) continue;
      for (const auto& t : u.tiles()) {
        EXPECT_LE(t.geometry().columns(), 32u);
        ASSERT_EQ(t.layers_size(), 1);
        EXPECT_EQ(t.layers(0).values_size(),
                  static_cast<int>(t.geometry().columns() * t.geometry().rows()));
        for (float v : t.layers(0).values()) observed += v > 0;
      }
    }
    EXPECT_GT(observed, 0);
  }

  auto store_count = client_->metrics();
  ASSERT_TRUE(store_count.ok());
  auto reset = client_->resetMap();
  ASSERT_TRUE(reset.ok()) << reset.status();
  EXPECT_GT(reset->map_version(), version);
  EXPECT_GT(reset->observations_deleted(), 0u);  // the store held them (--data-dir)
  ASSERT_TRUE(waitFor([](const v1::MapUpdate& u) { return u.reset() && u.tiles_size() > 0; }));
  auto after = client_->info();
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->map().observed_cells(), 0u);
  control.cancel();
  ASSERT_TRUE(watcher.get().ok());
}

TEST_F(Fleet, ASlowConsumerHoldsBackOnlyItself) {
  // The slow rover sends a long traverse and never reads its estimates. Its connection grants
  // the server a small receive window, so unread estimates soon fill the transport.
  grpc::ChannelArguments args;
  args.SetInt(GRPC_ARG_USE_LOCAL_SUBCHANNEL_POOL, 1);
  args.SetInt(GRPC_ARG_HTTP2_BDP_PROBE, 0);
  args.SetInt(GRPC_ARG_HTTP2_STREAM_LOOKAHEAD_BYTES, 16 * 1024);
  auto stub = v1::TerrainAdvisor::NewStub(
      grpc::CreateCustomChannel(server_->address(), grpc::InsecureChannelCredentials(), args));
  grpc::ClientContext slow_ctx;
  auto slow = stub->StreamTelemetry(&slow_ctx);
  const auto long_traverse = chunks("slow", 12);
  std::atomic<std::size_t> written{0};
  std::thread writer([&] {
    for (const auto& c : long_traverse) {
      if (!slow->Write(c)) break;
      ++written;
    }
  });
  std::this_thread::sleep_for(std::chrono::seconds(2));
  // Meanwhile another rover streams normally and gets every estimate.
  auto normal = client_->stream(chunks("normal"));
  ASSERT_TRUE(normal.ok()) << normal.status();
  EXPECT_GT(normal->size(), 5u);
  // Flow control: the server stopped reading the slow stream, so its writes are blocked.
  EXPECT_LT(written.load(), long_traverse.size())
      << "the server buffered a whole traverse for a client that reads nothing";
  slow_ctx.TryCancel();
  writer.join();
  (void)slow->Finish();
  // The slow stream is gone and nothing is stuck in the inference queue.
  for (int i = 0; i < 100; ++i) {
    auto m = client_->metrics();
    ASSERT_TRUE(m.ok());
    if (m->active_streams() == 0) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  auto m = client_->metrics();
  ASSERT_TRUE(m.ok());
  EXPECT_EQ(m->active_streams(), 0u);
  EXPECT_EQ(m->inference_queue_depth(), 0u);
}

TEST_F(Fleet, SigtermDrainsStreamsAndKeepsEveryAcknowledgedEstimate) {
  const auto data = *dir_ / "drain-data";
  auto args = serverArgs(false);
  args.insert(args.end(), {"--data-dir", data.string(), "--shutdown-grace", "1"});
  auto server = clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args,
                                              (*dir_ / "server-drain").string());
  ASSERT_TRUE(server.ok()) << server.status();
  clients::RegolithClient c((*server)->address());
  ASSERT_TRUE(c.waitReady(10).ok());
  std::atomic<int> acknowledged_fused{0};
  std::promise<void> some;
  std::atomic<bool> signalled{false};
  auto streamed = std::async(std::launch::async, [&] {
    return c.stream(chunks("draining", 3), {20.0}, [&](const v1::TerrainEstimate& e) {
      if (e.fused_cells() > 0) ++acknowledged_fused;
      if (acknowledged_fused == 5 && !signalled.exchange(true)) some.set_value();
    });
  });
  some.get_future().wait();
  auto code = (*server)->stop(20);  // SIGTERM mid-stream
  ASSERT_TRUE(code.ok()) << code.status();
  EXPECT_EQ(*code, 0) << "no clean exit after SIGTERM";
  // The stream was cut short by the shutdown, not by an error of its own.
  const auto result = streamed.get();
  if (!result.ok()) {
    EXPECT_TRUE(result.status().code() == absl::StatusCode::kCancelled ||
                result.status().code() == absl::StatusCode::kUnavailable)
        << result.status();
  }
  auto store = mapping::MapStore::open((data / "map.sqlite").string());
  ASSERT_TRUE(store.ok()) << store.status();
  EXPECT_EQ(*(*store)->integrityCheck(), "ok");
  EXPECT_GE(static_cast<int>(*(*store)->count()), acknowledged_fused.load());
}

TEST_F(Fleet, TilesAndDeadlines) {
  v1::GetMapTileRequest tile;
  tile.set_tile_size_cells(64);
  tile.set_tile_row(1);
  tile.set_tile_column(0);
  auto t = client_->getMapTile(tile);
  ASSERT_TRUE(t.ok()) << t.status();
  EXPECT_EQ(t->geometry().rows(), 56u);  // 120 rows: the second 64-row tile is clipped
  EXPECT_DOUBLE_EQ(t->geometry().min_y_m(), -30 + 64 * 0.5);
  EXPECT_EQ(t->layers_size(), 3);
  tile.set_tile_row(2);
  EXPECT_EQ(client_->getMapTile(tile).status().code(), absl::StatusCode::kOutOfRange);
  tile.set_tile_size_cells(33);
  EXPECT_EQ(client_->getMapTile(tile).status().code(), absl::StatusCode::kInvalidArgument);

  // A plan asking for more time than the client's deadline allows ends at the deadline.
  v1::PlanPathRequest plan;
  plan.mutable_start()->set_x_m(-10);
  plan.mutable_goal()->set_x_m(10);
  plan.set_planner(v1::PLANNER_RRT_STAR);
  plan.set_time_budget_s(30);
  const auto t0 = std::chrono::steady_clock::now();
  auto r = client_->plan(plan, 0.5);
  const double took = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  EXPECT_LT(took, 5.0);
  // RRT* with a capped budget still answers in time, or the deadline passes: never a hang.
  if (!r.ok()) {
    EXPECT_EQ(r.status().code(), absl::StatusCode::kDeadlineExceeded) << r.status();
  }
}

TEST_F(Fleet, PrintedConfigStartsAnEquivalentServer) {
  std::string command = std::string(REGOLITH_SERVER_BINARY);
  for (const auto& a : serverArgs(/*with_data_dir=*/false)) command += " '" + a + "'";
  command += " --inference-threads 2 --print-config";
  FILE* p = ::popen(command.c_str(), "r");
  ASSERT_NE(p, nullptr);
  std::string yaml;
  char buffer[4096];
  while (std::size_t n = std::fread(buffer, 1, sizeof buffer, p)) yaml.append(buffer, n);
  ASSERT_EQ(::pclose(p), 0) << yaml;
  EXPECT_NE(yaml.find("inference-threads: 2\n"), std::string::npos) << yaml;
  EXPECT_NE(yaml.find("# threads classifying windows"), std::string::npos) << yaml;
  const auto config = *dir_ / "server.yaml";
  std::ofstream(config) << yaml;
  auto second = clients::ServerProcess::start(REGOLITH_SERVER_BINARY, {"--config", config.string()},
                                              (*dir_ / "server-from-config").string());
  ASSERT_TRUE(second.ok()) << second.status();
  clients::RegolithClient c((*second)->address());
  ASSERT_TRUE(c.waitReady(10).ok());
  auto info = c.info();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->model().name(), "cnn-a");
  EXPECT_EQ(info->map().geometry().columns(), 120u);
  auto metrics = c.metrics();
  ASSERT_TRUE(metrics.ok());
  EXPECT_EQ(metrics->inference_threads(), 2u);
  // A bad value in the file is refused at start, naming the option.
  std::string bad = yaml;
  bad.replace(bad.find("inference-threads: 2\n"), 21, "inference-threads: 0\n");
  std::ofstream(*dir_ / "bad.yaml") << bad;
  EXPECT_FALSE(clients::ServerProcess::start(REGOLITH_SERVER_BINARY,
                                             {"--config", (*dir_ / "bad.yaml").string()},
                                             (*dir_ / "server-bad").string(), 10)
                   .ok());
}

}  // namespace
}  // namespace regolith
