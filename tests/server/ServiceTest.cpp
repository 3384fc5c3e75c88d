// The service in process: a real TerrainAdvisorService behind grpc::Server's in-process channel
// (no port, no child process), for what lies between the wire and the core: admission and
// roles, the stream limit, windowing and ordering under backpressure, and a model switch.

#include <grpcpp/grpcpp.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <thread>

#include "regolith/api/Telemetry.h"
#include "regolith/server/TerrainAdvisorService.h"
#include "regolith/sim/Rover.h"
#include "regolith/telemetry/ChannelLayout.h"

namespace regolith::server {
namespace {

namespace fs = std::filesystem;

// A small untrained network over all 18 channels, saved as a bundle directory.
void saveBundle(const fs::path& dir, const std::string& model_id, std::uint64_t seed,
                const std::string& architecture = "cnn") {
  classifier::BundleInfo info;
  info.model_id = model_id;
  info.class_names = {"rock", "sand"};
  info.input_channels = telemetry::ChannelLayout(true, 4).names();
  info.sample_rate_hz = 100;
  info.windows = {50, 25, 1};
  info.normalizer =
      classifier::Normalizer(std::vector<float>(18, 0.f), std::vector<float>(18, 1.f));
  info.spec.filters = {4};
  info.spec.kernels = {3};
  info.spec.pool = 2;
  info.spec.architecture = architecture;
  info.spec.lstm_units = {8};
  auto net = classifier::TerrainClassifier::create(info.spec, 18, 50, 2, seed);
  ASSERT_TRUE(net.ok());
  ASSERT_TRUE(classifier::ModelBundle(info, std::move(*net)).save(dir.string()).ok());
}

class ServiceTest : public ::testing::Test {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(fs::temp_directory_path() /
                        ("regolith_service_" + std::to_string(::getpid())));
    fs::create_directories(*dir_ / "models");
    saveBundle(*dir_ / "models" / "a", "model-a", 1);
    saveBundle(*dir_ / "models" / "b", "model-b", 2);
    saveBundle(*dir_ / "models" / "c", "model-c", 3, "cnn-lstm");
    auto site = sim::Site::generate([] {
      sim::SiteOptions o;
      o.width_m = o.height_m = 40;
      return o;
    }());
    ASSERT_TRUE(site.ok());
    sim::RoverOptions ro;
    ro.stop_probability = 0;
    ro.random_stops_per_min = 0;
    log_ = new telemetry::Recording(sim::simulateTraverse(*site, {{-10, -10}, {10, -10}}, ro));
    std::ofstream(*dir_ / "tokens.yaml")
        << "tokens:\n"
        << "  - {name: rover, sha256: " << sha256Hex("rover-token") << ", roles: [rover]}\n"
        << "  - {name: admin, sha256: " << sha256Hex("admin-token")
        << ", roles: [operator, admin]}\n";
  }
  static void TearDownTestSuite() {
    fs::remove_all(*dir_);
    delete dir_;
    delete log_;
  }

  // Starts a service with `options`, optionally with the token file.
  void start(ServiceOptions options, bool with_auth = false,
             const std::string& inference_precision = "bundle") {
    auto models = std::make_shared<ModelRegistry>(
        (*dir_ / "models").string(), std::vector<std::string>{"rock", "sand"}, inference_precision);
    ASSERT_TRUE(models->activate("a").ok());
    mapping::GridGeometry g;
    g.origin_m = {-20, -20};
    g.resolution_m = 0.5;
    g.rows = g.columns = 80;
    auto map = std::make_shared<mapping::TerrainMap>(
        g, *mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
        mapping::ClassCatalogue::rockAndSand());
    if (with_auth) {
      auto auth = Authenticator::fromYaml((*dir_ / "tokens.yaml").string(), 0);
      ASSERT_TRUE(auth.ok()) << auth.status();
      options.auth = std::move(*auth);
    }
    auto durable = mapping::DurableMap::open(map, {});
    ASSERT_TRUE(durable.ok());
    auto service = TerrainAdvisorService::create(models, std::move(*durable), nullptr, options);
    ASSERT_TRUE(service.ok()) << service.status();
    service_ = std::move(*service);
    grpc::ServerBuilder builder;
    builder.RegisterService(service_.get());
    server_ = builder.BuildAndStart();
    ASSERT_TRUE(server_);
    stub_ = v1::TerrainAdvisor::NewStub(server_->InProcessChannel(grpc::ChannelArguments()));
  }
  void TearDown() override {
    if (server_) {
      service_->beginShutdown();
      server_->Shutdown();
    }
  }

  // Streams `chunks`, with `token` when given; returns the estimates and the final status.
  std::pair<std::vector<v1::TerrainEstimate>, grpc::Status> stream(
      const std::vector<v1::TelemetryChunk>& chunks, const std::string& token = "") {
    grpc::ClientContext context;
    if (!token.empty()) context.AddMetadata("authorization", "Bearer " + token);
    auto call = stub_->StreamTelemetry(&context);
    // Read while writing: the server holds back reading when estimates go unread.
    std::vector<v1::TerrainEstimate> out;
    std::thread reader([&] {
      v1::TerrainEstimate e;
      while (call->Read(&e)) out.push_back(e);
    });
    for (const auto& c : chunks) {
      if (!call->Write(c)) break;
    }
    call->WritesDone();
    reader.join();
    return {out, call->Finish()};
  }

  // Loads `name` from the library (the call must succeed); its ModelInfo.
  v1::ModelInfo loadModel(const std::string& name) {
    grpc::ClientContext context;
    v1::LoadModelRequest request;
    request.set_name(name);
    v1::ModelInfo loaded;
    EXPECT_TRUE(stub_->LoadModel(&context, request, &loaded).ok()) << name;
    return loaded;
  }

  std::vector<v1::TelemetryChunk> chunks(const std::string& rover, int samples = 20) const {
    return *api::chunksFromRecording(*log_, rover, 4, samples);
  }

  static fs::path* dir_;
  static telemetry::Recording* log_;
  std::unique_ptr<TerrainAdvisorService> service_;
  std::unique_ptr<grpc::Server> server_;
  std::unique_ptr<v1::TerrainAdvisor::Stub> stub_;
};

fs::path* ServiceTest::dir_ = nullptr;
telemetry::Recording* ServiceTest::log_ = nullptr;

TEST_F(ServiceTest, WindowsComeBackInOrderUnderBackpressure) {
  ServiceOptions options;
  options.batcher.max_queued_windows = 2;  // the stream must wait for room again and again
  options.batcher.max_batch_windows = 1;
  start(options);
  const auto [estimates, status] = stream(chunks("rover-1", 400));
  ASSERT_TRUE(status.ok()) << status.error_message();
  // 50-sample windows every 25 samples over the whole log (the rover never stops).
  const auto expected = static_cast<std::size_t>((log_->sampleCount() - 50) / 25 + 1);
  ASSERT_EQ(estimates.size(), expected);
  for (std::size_t i = 0; i < estimates.size(); ++i) {
    EXPECT_EQ(estimates[i].window_index(), i);
    EXPECT_EQ(estimates[i].span().start_ns(), static_cast<std::uint64_t>(log_->time_ns[25 * i]));
    EXPECT_FALSE(estimates[i].idle());
    EXPECT_EQ(estimates[i].model_id(), "model-a");
  }
  grpc::ClientContext context;
  v1::ServerMetrics metrics;
  ASSERT_TRUE(stub_->GetMetrics(&context, v1::GetMetricsRequest(), &metrics).ok());
  EXPECT_GT(metrics.queue_full_waits(), 0u) << "the queue of 2 should have filled";
  EXPECT_EQ(metrics.windows_total(), expected);
}

TEST_F(ServiceTest, WatchFleetShowsEachRoverItsLatestEstimateAndTrack) {
  start(ServiceOptions());
  const auto [estimates, status] = stream(chunks("rover-7"));
  ASSERT_TRUE(status.ok()) << status.error_message();
  ASSERT_FALSE(estimates.empty());

  grpc::ClientContext context;
  v1::WatchFleetRequest request;
  request.set_track_points(5);
  request.set_interval_ms(100);
  auto reader = stub_->WatchFleet(&context, request);
  v1::FleetUpdate update;
  ASSERT_TRUE(reader->Read(&update));
  EXPECT_TRUE(update.initial());
  ASSERT_EQ(update.rovers_size(), 1);
  // The server closes the stream just after the client sees it end: the close comes at once or
  // in the next update.
  for (int i = 0; i < 20 && update.rovers(0).streaming(); ++i) ASSERT_TRUE(reader->Read(&update));
  const auto& rover = update.rovers(0);
  EXPECT_EQ(rover.rover_id(), "rover-7");
  EXPECT_FALSE(rover.streaming());
  EXPECT_EQ(rover.windows(), estimates.size());
  EXPECT_EQ(rover.latest().window_index(), estimates.back().window_index());
  ASSERT_EQ(rover.track_size(), 5);  // the last five window positions, oldest first
  EXPECT_DOUBLE_EQ(rover.track(4).x_m(), estimates.back().position().x_m());
  EXPECT_DOUBLE_EQ(rover.track(3).x_m(), estimates[estimates.size() - 2].position().x_m());
  EXPECT_GT(rover.updated_unix_ms(), 0);

  // A second rover streams: the next update carries it alone.
  const auto second = stream(chunks("rover-8"));
  ASSERT_TRUE(second.second.ok());
  ASSERT_TRUE(reader->Read(&update));
  EXPECT_FALSE(update.initial());
  ASSERT_GE(update.rovers_size(), 1);
  for (const auto& r : update.rovers()) EXPECT_EQ(r.rover_id(), "rover-8");
  EXPECT_EQ(update.rovers_known(), 2u);
  context.TryCancel();
  reader->Finish();

  // With increments, each position is sent once: a second watch gets each rover's track, then
  // only the positions added since, numbered to continue it.
  grpc::ClientContext incremental;
  request.set_track_increments(true);
  request.set_track_points(FleetBoard::kMaxTrackPoints);
  auto increments = stub_->WatchFleet(&incremental, request);
  ASSERT_TRUE(increments->Read(&update));
  ASSERT_EQ(update.rovers_size(), 2);
  ASSERT_EQ(update.rovers(1).rover_id(), "rover-8");
  EXPECT_EQ(static_cast<std::size_t>(update.rovers(1).track_size()), second.first.size());
  EXPECT_EQ(update.rovers(1).track_first_window(), 1u);
  const auto third = stream(chunks("rover-7", 20));  // rover-7 again: new positions only
  ASSERT_TRUE(third.second.ok());
  std::uint64_t sent_after = estimates.size();
  for (int i = 0; i < 20; ++i) {
    ASSERT_TRUE(increments->Read(&update));
    for (const auto& r : update.rovers()) {
      ASSERT_EQ(r.rover_id(), "rover-7");
      if (r.track_size() == 0) continue;
      EXPECT_EQ(r.track_first_window(), sent_after + 1) << "continues what was sent";
      sent_after += static_cast<std::uint64_t>(r.track_size());
    }
    if (sent_after == 2 * estimates.size()) break;
  }
  EXPECT_EQ(sent_after, 2 * estimates.size());
  incremental.TryCancel();
  increments->Finish();

  grpc::ClientContext too_long;
  request.set_track_points(FleetBoard::kMaxTrackPoints + 1);
  auto refused = stub_->WatchFleet(&too_long, request);
  EXPECT_FALSE(refused->Read(&update));
  const auto s = refused->Finish();
  EXPECT_EQ(s.error_code(), grpc::StatusCode::INVALID_ARGUMENT);
  EXPECT_NE(s.error_message().find("track_points"), std::string::npos) << s.error_message();
}

TEST(FleetBoard, ForgetsTheOldestSilentRoversAndKeepsTracksBounded) {
  FleetBoard board(/*max_rovers=*/3, /*track_points=*/4);
  board.streamOpened("streaming");
  for (int i = 0; i < 10; ++i) {
    v1::TerrainEstimate e;
    e.set_rover_id("invented-" + std::to_string(i));
    e.mutable_position()->set_x_m(i);
    board.record(e);
  }
  EXPECT_EQ(board.size(), 3u);  // the streaming rover and the two newest silent ones
  const auto all = board.changedSince(0, 100);
  ASSERT_EQ(all.size(), 3u);
  EXPECT_EQ(all[0].rover_id(), "invented-8");
  EXPECT_EQ(all[1].rover_id(), "invented-9");
  EXPECT_EQ(all[2].rover_id(), "streaming");
  EXPECT_TRUE(all[2].streaming());

  const std::uint64_t seen = board.revision();
  for (int i = 0; i < 10; ++i) {
    v1::TerrainEstimate e;
    e.set_rover_id("invented-9");
    e.mutable_position()->set_x_m(100 + i);
    board.record(e);
  }
  const auto changed = board.changedSince(seen, 100);
  ASSERT_EQ(changed.size(), 1u);
  ASSERT_EQ(changed[0].track_size(), 4);  // at most track_points kept
  EXPECT_DOUBLE_EQ(changed[0].track(0).x_m(), 106);
  EXPECT_DOUBLE_EQ(changed[0].track(3).x_m(), 109);
  EXPECT_EQ(changed[0].windows(), 11u);
  EXPECT_EQ(board.changedSince(seen, 2)[0].track_size(), 2);
}

TEST_F(ServiceTest, TokensAndRolesAreCheckedPerCall) {
  start({}, /*with_auth=*/true);
  auto [none, refused] = stream(chunks("rover-1"), "");
  EXPECT_EQ(refused.error_code(), grpc::StatusCode::UNAUTHENTICATED);
  auto [estimates, ok] = stream(chunks("rover-1"), "rover-token");
  EXPECT_TRUE(ok.ok()) << ok.error_message();
  EXPECT_FALSE(estimates.empty());

  grpc::ClientContext as_rover;
  as_rover.AddMetadata("authorization", "Bearer rover-token");
  v1::ResetMapResponse reset;
  EXPECT_EQ(stub_->ResetMap(&as_rover, v1::ResetMapRequest(), &reset).error_code(),
            grpc::StatusCode::PERMISSION_DENIED);
  grpc::ClientContext as_admin;
  as_admin.AddMetadata("authorization", "Bearer admin-token");
  EXPECT_TRUE(stub_->ResetMap(&as_admin, v1::ResetMapRequest(), &reset).ok());
  grpc::ClientContext forged;
  forged.AddMetadata("authorization", "Bearer admin-token-x");
  v1::ServerInfo info;
  EXPECT_EQ(stub_->GetServerInfo(&forged, v1::GetServerInfoRequest(), &info).error_code(),
            grpc::StatusCode::UNAUTHENTICATED);
}

TEST_F(ServiceTest, StreamsOverTheLimitAreRefusedWithTheLimit) {
  ServiceOptions options;
  options.max_streams = 1;
  start(options);
  grpc::ClientContext first;
  auto open = stub_->StreamTelemetry(&first);
  ASSERT_TRUE(open->Write(chunks("rover-1").front()));
  // The first stream is counted once the server has started it; ask until it has.
  for (int i = 0; i < 200; ++i) {
    grpc::ClientContext context;
    v1::ServerMetrics m;
    ASSERT_TRUE(stub_->GetMetrics(&context, v1::GetMetricsRequest(), &m).ok());
    if (m.active_streams() == 1) break;
    std::this_thread::sleep_for(std::chrono::milliseconds(10));
  }
  auto [estimates, second] = stream(chunks("rover-2"));
  EXPECT_EQ(second.error_code(), grpc::StatusCode::RESOURCE_EXHAUSTED);
  EXPECT_NE(second.error_message().find("limit of 1 streams"), std::string::npos)
      << second.error_message();
  open->WritesDone();
  v1::TerrainEstimate e;
  while (open->Read(&e)) {
  }
  EXPECT_TRUE(open->Finish().ok());
}

TEST_F(ServiceTest, ALoadedModelAnswersTheNextWindows) {
  start({});
  const auto all = chunks("rover-1", 100);
  const std::vector<v1::TelemetryChunk> first_half(all.begin(), all.begin() + all.size() / 2);
  auto [before, ok] = stream(first_half);
  ASSERT_TRUE(ok.ok());
  ASSERT_FALSE(before.empty());
  EXPECT_EQ(before.back().model_id(), "model-a");

  grpc::ClientContext context;
  v1::LoadModelRequest load;
  load.set_name("b");
  v1::ModelInfo loaded;
  ASSERT_TRUE(stub_->LoadModel(&context, load, &loaded).ok());
  EXPECT_EQ(loaded.model_id(), "model-b");
  EXPECT_EQ(loaded.generation(), 2u);
  auto [after, ok2] = stream(first_half);
  ASSERT_TRUE(ok2.ok());
  ASSERT_EQ(after.size(), before.size()) << "same windows: both models read the same layout";
  for (const auto& e : after) EXPECT_EQ(e.model_id(), "model-b");

  grpc::ClientContext unknown_context;
  load.set_name("../a");
  EXPECT_EQ(stub_->LoadModel(&unknown_context, load, &loaded).error_code(),
            grpc::StatusCode::INVALID_ARGUMENT);
}

// Whether this build runs int16 at all (a vector unit with 16-bit multiply-adds).
bool int16Available() {
  classifier::ModelSpec s;
  s.architecture = "cnn-lstm";
  s.inference_precision = "int16";
  auto net = classifier::TerrainClassifier::create(s, 2, 16, 2, 1);
  return net.ok() && net->inferencePrecision() == "int16";
}

// --inference-precision int16 overrides the bundles' fp32 for every model loaded; the active
// model reports what it runs in (fp32 on a vector unit without the 16-bit multiply-add), a
// listed one what its bundle asks.
TEST_F(ServiceTest, TheServersInferencePrecisionOverridesTheBundles) {
  start({}, false, "int16");
  const std::string runs = int16Available() ? "int16" : "fp32";
  EXPECT_EQ(loadModel("a").inference_precision(), runs) << "a cnn";
  const auto lstm = loadModel("c");
  EXPECT_EQ(lstm.inference_precision(), runs) << "a cnn-lstm";
  if (int16Available()) {
    grpc::ClientContext info_context;
    v1::ServerInfo info;
    ASSERT_TRUE(stub_->GetServerInfo(&info_context, {}, &info).ok());
    EXPECT_EQ(info.model().inference_precision(), "int16");
  }
  auto [estimates, ok] = stream(chunks("rover-1", 100));
  ASSERT_TRUE(ok.ok()) << ok.error_message();
  ASSERT_FALSE(estimates.empty());
  EXPECT_EQ(estimates.back().model_id(), "model-c");
  grpc::ClientContext list_context;
  v1::ListModelsResponse list;
  ASSERT_TRUE(stub_->ListModels(&list_context, {}, &list).ok());
  for (const auto& m : list.models()) EXPECT_EQ(m.inference_precision(), "fp32") << m.name();
}

// LoadModel's novelty share: outside [0.001, 0.5] (or not a number) is INVALID_ARGUMENT, a
// bundle without a novelty model FAILED_PRECONDITION, each naming the field; the active model
// stays.
TEST_F(ServiceTest, LoadModelRefusesANoveltyShareItCannotSet) {
  start({});
  const auto load = [&](double share) {
    grpc::ClientContext context;
    v1::LoadModelRequest request;
    request.set_name("b");
    request.set_novelty_false_alarm(share);
    v1::ModelInfo loaded;
    const auto status = stub_->LoadModel(&context, request, &loaded);
    EXPECT_NE(status.error_message().find("novelty_false_alarm"), std::string::npos)
        << status.error_message();
    return status.error_code();
  };
  for (const double share : {0.7, -0.01, 0.0001, std::nan("")}) {
    SCOPED_TRACE(share);
    EXPECT_EQ(load(share), grpc::StatusCode::INVALID_ARGUMENT);
  }
  // Bundle "b" has no novelty model: a share is asked of it that it cannot set.
  EXPECT_EQ(load(0.02), grpc::StatusCode::FAILED_PRECONDITION);
  grpc::ClientContext info_context;
  v1::ServerInfo info;
  ASSERT_TRUE(stub_->GetServerInfo(&info_context, {}, &info).ok());
  EXPECT_EQ(info.model().name(), "a");
}

TEST_F(ServiceTest, WithoutTheFlagEachBundleKeepsItsOwnPrecision) {
  start({});
  EXPECT_EQ(loadModel("c").inference_precision(), "fp32");
}

}  // namespace
}  // namespace regolith::server
