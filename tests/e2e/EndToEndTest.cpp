// End to end: a real regolith-server on a loopback port, driven by the real client.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>
#include <sstream>
#include <thread>

#include "E2eSupport.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/Training.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/MapStore.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/sim/Rover.h"
#include "regolith/telemetry/LabelledCsv.h"
#include "regolith/telemetry/Windowing.h"

namespace regolith {
namespace {
namespace fs = std::filesystem;

class EndToEnd : public e2e::ServerSuite<EndToEnd> {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(e2e::freshDir("e2e"));
    const std::string model = (*dir_ / "model").string();
    ASSERT_TRUE(e2e::trainSmallModel(*dir_, model, /*traverses=*/3, /*epochs=*/2).ok());
    mission_ = new telemetry::Recording(e2e::missionLog());
    startServer({"--model", model, "--map-origin", "-30,-30", "--map-size", "60,60", "--resolution",
                 "0.5"});
  }

  void SetUp() override {
    ASSERT_NE(server_, nullptr);
    client_ = std::make_unique<clients::RegolithClient>(server_->address());
    ASSERT_TRUE(client_->waitReady(10).ok());
  }

  std::vector<v1::TelemetryChunk> missionChunks(const std::string& rover,
                                                Eigen::Index samples = -1) {
    telemetry::Recording r = *mission_;
    if (samples > 0 && samples < r.sampleCount()) {
      r.time_ns.resize(static_cast<std::size_t>(samples));
      r.labels.resize(static_cast<std::size_t>(samples));
      r.values = r.values.leftCols(samples).eval();
    }
    return *api::chunksFromRecording(r, rover, 4, 50);
  }

  // The suite's bundle copied to `to`, and its bundle.yaml's text (for a test to rewrite).
  static std::string copyOfTheModel(const fs::path& to) {
    fs::create_directories(to);
    for (const auto& f : fs::directory_iterator(*dir_ / "model"))
      fs::copy_file(f.path(), to / f.path().filename(), fs::copy_options::overwrite_existing);
    std::ifstream in(to / "bundle.yaml");
    return std::string(std::istreambuf_iterator<char>(in), {});
  }

  std::unique_ptr<clients::RegolithClient> client_;
};

TEST_F(EndToEnd, StreamsEstimatesUpdatesTheMapAndPlansARoute) {
  auto info_before = client_->info();
  ASSERT_TRUE(info_before.ok()) << info_before.status();
  EXPECT_EQ(info_before->model().window_samples(), 400u);
  EXPECT_EQ(info_before->model().input_channels_size(), 18);

  auto estimates = client_->stream(missionChunks("rover-a"));
  ASSERT_TRUE(estimates.ok()) << estimates.status();
  // The windows training's rule cuts from the same log: 400 samples every 100, restarting
  // after each stop, with the windows reaching into a stop flagged idle.
  const auto& model = info_before->model();
  ASSERT_GT(model.idle_speed_channels_size(), 0) << "simulator models carry the standstill rule";
  telemetry::IdleRule idle;
  for (const auto& c : model.idle_speed_channels()) {
    const auto it = std::find(model.input_channels().begin(), model.input_channels().end(), c);
    idle.speed_rows.push_back(static_cast<int>(it - model.input_channels().begin()));
  }
  idle.threshold = model.idle_threshold();
  idle.min_frames = telemetry::IdleRule::framesFor(model.idle_min_seconds(), 100);
  telemetry::StreamWindower windower({400, 100, 1}, model.input_channels_size(), idle);
  const auto rows = mission_->columnIndices(
      std::vector<std::string>(model.input_channels().begin(), model.input_channels().end()));
  ASSERT_TRUE(rows.ok());
  std::vector<std::pair<std::int64_t, bool>> expected;  // window end, idle
  std::vector<float> frame(rows->size());
  for (Eigen::Index i = 0; i < mission_->sampleCount(); ++i) {
    for (std::size_t c = 0; c < rows->size(); ++c) frame[c] = mission_->values((*rows)[c], i);
    if (windower.push(mission_->time_ns[i], frame.data()))
      expected.emplace_back(windower.windowEndNs(), windower.windowIdle());
  }
  ASSERT_EQ(estimates->size(), expected.size());
  // The bundle carries a novelty model from training (density and entropy); each estimate is
  // scored and flagged by it.
  ASSERT_TRUE(info_before->model().has_novelty_threshold());
  EXPECT_TRUE(info_before->model().novelty_uses_density());
  EXPECT_DOUBLE_EQ(info_before->model().novelty_false_alarm(), 0.05);  // train's default
  std::size_t novel = 0, scored = 0, idle_windows = 0;
  for (std::size_t i = 0; i < estimates->size(); ++i) {
    const auto& e = (*estimates)[i];
    EXPECT_EQ(e.window_index(), i);
    EXPECT_EQ(e.rover_id(), "rover-a");
    EXPECT_EQ(static_cast<std::int64_t>(e.span().end_ns()), expected[i].first) << i;
    EXPECT_NEAR(static_cast<double>(e.span().end_ns() - e.span().start_ns()), 399 * 1e7, 1e3);
    EXPECT_EQ(e.idle(), expected[i].second) << i;
    if (e.idle()) {  // standing still: not classified, nothing fused
      ++idle_windows;
      EXPECT_EQ(e.class_probabilities_size(), 0);
      EXPECT_EQ(e.fused_cells(), 0u);
      EXPECT_EQ(e.mc_samples(), 0u);
      continue;
    }
    EXPECT_EQ(e.novel(), e.novelty_score() > 1) << i;
    scored += e.novelty_score() > 0;
    novel += e.novel();
    ASSERT_EQ(e.class_probabilities_size(), 2);
    EXPECT_NEAR(e.class_probabilities(0) + e.class_probabilities(1), 1.0, 1e-5);
    EXPECT_GE(e.mutual_information_nats(), 0);
    EXPECT_EQ(e.mc_samples(), 30u) << "the defaults: 3 ensemble members x 10 MC-dropout passes";
  }
  EXPECT_GT(idle_windows, 0u) << "the mission stops at waypoints";
  EXPECT_GT((*estimates)[estimates->size() / 2].fused_cells(), 0u);
  EXPECT_LT(novel, estimates->size()) << "the mission drives known terrain";
  EXPECT_GT(scored, estimates->size() / 2);

  auto info_after = client_->info();
  ASSERT_TRUE(info_after.ok());
  EXPECT_GT(info_after->map().version(), info_before->map().version());
  EXPECT_GT(info_after->map().observed_cells(), 100u);

  v1::GetMapRequest map_request;
  map_request.add_layers(v1::MAP_LAYER_COST);
  map_request.add_layers(v1::MAP_LAYER_CLASS_PROBABILITY);
  auto map = client_->getMap(map_request);
  ASSERT_TRUE(map.ok()) << map.status();
  ASSERT_EQ(map->layers_size(), 3);  // cost + one probability per class
  EXPECT_EQ(map->layers(0).values_size(), 120 * 120);
  int finite = 0;
  for (float v : map->layers(0).values()) finite += std::isfinite(v);
  EXPECT_EQ(static_cast<std::uint64_t>(finite), info_after->map().observed_cells());

  v1::PlanPathRequest plan;
  plan.mutable_start()->set_x_m(-20);
  plan.mutable_start()->set_y_m(-20);
  plan.mutable_goal()->set_x_m(15);
  plan.mutable_goal()->set_y_m(20);
  plan.set_risk_weight(1.0);
  plan.set_time_budget_s(0.5);
  auto route = client_->plan(plan);
  ASSERT_TRUE(route.ok()) << route.status();
  ASSERT_GE(route->waypoints_size(), 2);
  EXPECT_TRUE(route->report().exact());
  EXPECT_GT(route->report().length_m(), std::hypot(35.0, 40.0) - 0.5);
  EXPECT_GE(route->report().ratio_to_grid_optimum(), 0.9);
  EXPECT_EQ(route->waypoints_geographic_size(), route->waypoints_size());

  const auto tif = (*dir_ / "export.tif").string();
  v1::ExportMapRequest exp;
  exp.set_format(v1::EXPORT_FORMAT_GEOTIFF);
  auto bytes = client_->exportMap(exp, tif);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  auto raster = mapping::readGeoTiff(tif);
  ASSERT_TRUE(raster.ok()) << raster.status();
  EXPECT_EQ(raster->geometry.columns, 120);
  EXPECT_FALSE(raster->crs_wkt.empty());

  // The fast codec gives the same values; a level the codec does not take is refused up front.
  const auto zstd_tif = (*dir_ / "export-zstd.tif").string();
  exp.set_compression(v1::TIFF_COMPRESSION_ZSTD);
  ASSERT_TRUE(client_->exportMap(exp, zstd_tif).ok());
  auto zstd = mapping::readGeoTiff(zstd_tif);
  ASSERT_TRUE(zstd.ok()) << zstd.status();
  ASSERT_EQ(zstd->bands.size(), raster->bands.size());
  for (std::size_t b = 0; b < raster->bands.size(); ++b) {
    const auto& x = raster->bands[b].values;
    const auto& y = zstd->bands[b].values;
    EXPECT_EQ((x.array() == y.array() || (x.array().isNaN() && y.array().isNaN())).count(),
              x.size())
        << raster->bands[b].name;
  }
  exp.set_compression(v1::TIFF_COMPRESSION_DEFLATE);
  exp.set_compression_level(13);
  auto refused = client_->exportMap(exp, (*dir_ / "refused.tif").string());
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument) << refused.status();
  EXPECT_NE(refused.status().message().find("compression_level"), std::string::npos)
      << refused.status();
  exp.set_compression_level(0);

  // Rehearsal on the saved map, with no server: the deterministic grid optimum over the
  // exported snapshot matches the server's (Float32 bands: to a relative 1e-4).
  auto saved = mapping::readSnapshotGeoTiff(tif);
  ASSERT_TRUE(saved.ok()) << saved.status();
  auto field = planner::CostField::build(*saved, {1.0});
  ASSERT_TRUE(field.ok());
  auto grid = planner::gridOptimalRoute(*field, {-20, -20}, {15, 20});
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_NEAR(field->routeCost(*grid), route->report().grid_optimal_cost(),
              1e-4 * route->report().grid_optimal_cost());
}

TEST_F(EndToEnd, MalformedChunksEndOnlyTheirStream) {
  // A good stream runs while bad ones are rejected.
  std::thread good([&] {
    auto e = client_->stream(missionChunks("rover-good", 3000),
                             {120.0});  // 30 s of log at 120x real time
    EXPECT_TRUE(e.ok()) << e.status();
    if (e.ok()) {
      EXPECT_EQ(e->size(), 27u);
    }
  });
  const auto expectRejected = [&](std::vector<v1::TelemetryChunk> chunks,
                                  const std::string& field) {
    auto r = client_->stream(chunks);
    ASSERT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << r.status();
    EXPECT_NE(r.status().message().find(field), std::string::npos) << r.status();
  };
  auto nan = missionChunks("rover-nan", 500);
  nan[3].mutable_imu(7)->set_linear_acceleration_z_m_s2(std::nan(""));
  expectRejected(nan, "imu[7].linear_acceleration_z_m_s2");

  auto wheels = missionChunks("rover-wheels", 500);
  wheels[2].mutable_joints(0)->mutable_wheels()->RemoveLast();
  expectRejected(wheels, "joints[0].wheels: expected 4 wheels, got 3");

  auto backwards = missionChunks("rover-back", 500);
  backwards[4].mutable_imu(10)->set_time_ns(backwards[4].imu(9).time_ns() - 1);
  expectRejected(backwards, "imu[10].time_ns");

  auto anonymous = missionChunks("", 100);
  expectRejected(anonymous, "rover_id");
  good.join();
  EXPECT_TRUE(server_->running());
  EXPECT_TRUE(client_->info().ok()) << "server must stay up";
}

TEST_F(EndToEnd, AcknowledgedEstimatesSurviveSigkill) {
  const auto data_dir = (*dir_ / "durable").string();
  const std::vector<std::string> args = {"--model",      (*dir_ / "model").string(),
                                         "--map-origin", "-30,-30",
                                         "--map-size",   "60,60",
                                         "--data-dir",   data_dir};
  auto first = clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args,
                                             (*dir_ / "durable-server-1").string());
  ASSERT_TRUE(first.ok()) << first.status();
  clients::RegolithClient c1((*first)->address());
  ASSERT_TRUE(c1.waitReady(10).ok());
  auto acked = c1.stream(missionChunks("rover-durable", 6000));
  ASSERT_TRUE(acked.ok()) << acked.status();
  ASSERT_GT(acked->size(), 40u);
  v1::GetMapRequest request;
  request.add_layers(v1::MAP_LAYER_CLASS_PROBABILITY);
  request.add_layers(v1::MAP_LAYER_OBSERVATION_COUNT);
  auto before = c1.getMap(request);
  ASSERT_TRUE(before.ok());
  (*first)->kill9();  // a crash: no shutdown, no flush

  {
    auto store = mapping::MapStore::open(data_dir + "/map.sqlite");
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_EQ(*(*store)->integrityCheck(), "ok");
  }
  auto second = clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args,
                                              (*dir_ / "durable-server-2").string());
  ASSERT_TRUE(second.ok()) << second.status();
  clients::RegolithClient c2((*second)->address());
  ASSERT_TRUE(c2.waitReady(10).ok());
  auto after = c2.getMap(request);
  ASSERT_TRUE(after.ok());
  EXPECT_EQ(after->map_version(), before->map_version());
  ASSERT_EQ(after->layers_size(), before->layers_size());
  for (int l = 0; l < before->layers_size(); ++l) {
    const auto& a = before->layers(l).values();
    const auto& b = after->layers(l).values();
    ASSERT_EQ(a.size(), b.size());
    int differing = 0;
    for (int i = 0; i < a.size(); ++i)
      differing += !(a[i] == b[i] || (std::isnan(a[i]) && std::isnan(b[i])));
    EXPECT_EQ(differing, 0) << before->layers(l).name() << ": the reloaded map differs";
  }
  EXPECT_TRUE((*second)->stop().ok());
}

// The server's --novelty-false-alarm moves the served model's operating point: GetServerInfo
// reports the share in effect, and under a stricter share than the bundle's own 5 % the same
// mission's estimates score lower (a score is the statistic over the threshold) and flag no more
// of them (this small model finds nearly all of the mission novel at either share). A bundle
// without the validation statistic's quantiles (written before session 27) cannot be moved, and
// the server says so at start.
TEST_F(EndToEnd, TheServersNoveltyShareMovesTheThreshold) {
  struct Novelty {
    int flagged = 0;
    double score_sum = 0;
  };
  const auto novelty = [&](clients::RegolithClient& c, const std::string& rover) {
    auto estimates = c.stream(missionChunks(rover, 6000));
    EXPECT_TRUE(estimates.ok()) << estimates.status();
    Novelty n;
    for (const auto& e : *estimates) n.flagged += e.novel(), n.score_sum += e.novelty_score();
    return n;
  };
  const Novelty own = novelty(*client_, "rover-own-share");
  const std::vector<std::string> args = {
      "--model", (*dir_ / "model").string(), "--map-origin", "-30,-30", "--map-size",
      "60,60",   "--novelty-false-alarm",    "0.001"};
  auto strict = clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args,
                                              (*dir_ / "strict-server").string());
  ASSERT_TRUE(strict.ok()) << strict.status();
  clients::RegolithClient c((*strict)->address());
  ASSERT_TRUE(c.waitReady(10).ok());
  auto info = c.info();
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_DOUBLE_EQ(info->model().novelty_false_alarm(), 0.001);
  const Novelty moved = novelty(c, "rover-strict-share");
  ASSERT_GT(own.score_sum, 0);
  // The threshold rises about 4 % here; the MC passes move the sum by about 0.1 %.
  EXPECT_LT(moved.score_sum, 0.99 * own.score_sum)
      << "the server's share did not move the threshold";
  EXPECT_LE(moved.flagged, own.flagged);
  EXPECT_TRUE((*strict)->stop().ok());

  const fs::path older = *dir_ / "model-without-quantiles";
  std::string yaml = copyOfTheModel(older);
  const auto at = yaml.find("  statistic_quantiles:");
  ASSERT_NE(at, std::string::npos);
  yaml.erase(at, yaml.find('\n', at) + 1 - at);
  std::ofstream(older / "bundle.yaml") << yaml;
  std::vector<std::string> older_args = args;
  older_args[1] = older.string();
  auto refused = clients::ServerProcess::start(REGOLITH_SERVER_BINARY, older_args,
                                               (*dir_ / "older-server").string());
  ASSERT_FALSE(refused.ok());
  EXPECT_NE(std::string(refused.status().message()).find("--novelty-false-alarm"),
            std::string::npos)
      << refused.status();
}

// Novel terrain end to end: a model whose novelty threshold every window exceeds (an
// entropy-only threshold of 0, as older bundles store it) flags every estimate; the map's novelty
// layer is 1 wherever it fused; the planner prices that ground as never observed (the default) or
// from its evidence when told to trust it.
TEST_F(EndToEnd, NovelEstimatesReachTheMapsNoveltyLayerAndThePlanner) {
  const fs::path model = *dir_ / "model-all-novel";
  std::string yaml = copyOfTheModel(model);
  const auto at = yaml.find("\nnovelty:\n");
  ASSERT_NE(at, std::string::npos);
  auto end = yaml.find('\n', at + 1);
  while (end != std::string::npos && yaml.compare(end + 1, 2, "  ") == 0)
    end = yaml.find('\n', end + 1);
  yaml.replace(at + 1, (end == std::string::npos ? yaml.size() : end + 1) - (at + 1),
               "novelty_threshold_nats: 0\n");
  std::ofstream(model / "bundle.yaml") << yaml;

  auto server = clients::ServerProcess::start(
      REGOLITH_SERVER_BINARY,
      {"--model", model.string(), "--map-origin", "-30,-30", "--map-size", "60,60"},
      (*dir_ / "novel-server").string());
  ASSERT_TRUE(server.ok()) << server.status();
  clients::RegolithClient c((*server)->address());
  ASSERT_TRUE(c.waitReady(10).ok());
  auto estimates = c.stream(missionChunks("rover-novel", 6000));
  ASSERT_TRUE(estimates.ok()) << estimates.status();
  ASSERT_GT(estimates->size(), 40u);
  for (const auto& e : *estimates) {
    if (!e.idle()) {
      EXPECT_TRUE(e.novel()) << e.window_index();
    }
  }

  v1::GetMapRequest request;
  request.add_layers(v1::MAP_LAYER_NOVELTY);
  request.add_layers(v1::MAP_LAYER_OBSERVATION_COUNT);
  auto map = c.getMap(request);
  ASSERT_TRUE(map.ok()) << map.status();
  ASSERT_EQ(map->layers_size(), 2);
  EXPECT_EQ(map->layers(0).name(), "novelty");
  int observed = 0;
  for (int i = 0; i < map->layers(0).values_size(); ++i) {
    if (map->layers(1).values(i) > 0) {
      ++observed;
      EXPECT_FLOAT_EQ(map->layers(0).values(i), 1.f) << "cell " << i;
    } else {
      EXPECT_TRUE(std::isnan(map->layers(0).values(i))) << "cell " << i;
    }
  }
  EXPECT_GT(observed, 50);

  // Along the driven track: all of it is novel, so all of it is priced as unknown ground.
  const auto& track = *mission_;
  const auto xi = *track.columnIndex("x_m"), yi = *track.columnIndex("y_m");
  v1::PlanPathRequest plan;
  plan.mutable_start()->set_x_m(track.values(xi, 1000));
  plan.mutable_start()->set_y_m(track.values(yi, 1000));
  plan.mutable_goal()->set_x_m(track.values(xi, 3000));
  plan.mutable_goal()->set_y_m(track.values(yi, 3000));
  plan.set_risk_weight(1.0);
  plan.set_time_budget_s(0.3);
  plan.set_unknown_cells(v1::UNKNOWN_CELL_POLICY_FORBIDDEN);
  const auto as_unknown = c.plan(plan);
  ASSERT_FALSE(as_unknown.ok()) << "novel ground is forbidden with unknown ground";
  plan.set_unknown_cells(v1::UNKNOWN_CELL_POLICY_PRIOR);
  auto priced = c.plan(plan);
  ASSERT_TRUE(priced.ok()) << priced.status();
  EXPECT_NEAR(priced->report().unknown_fraction(), 1.0, 1e-9);
  EXPECT_NEAR(priced->report().max_uncertainty(), 1.0, 1e-9);
  plan.set_novel_cells(v1::NOVEL_CELL_POLICY_TRUST);
  auto trusted = c.plan(plan);
  ASSERT_TRUE(trusted.ok()) << trusted.status();
  // Trusted, the cells keep their evidence: their estimates' uncertainty instead of the maximal
  // one. (Whether that is cheaper depends on what they were estimated as: the uniform prior's
  // mean cost undercuts a costly class, and this two-epoch model is far from sure.)
  EXPECT_LT(trusted->report().unknown_fraction(), 0.9);
  EXPECT_LT(trusted->report().mean_uncertainty(), priced->report().mean_uncertainty());
  EXPECT_NE(trusted->report().cost(), priced->report().cost());
  plan.set_novel_cells(static_cast<v1::NovelCellPolicy>(7));
  const auto bad = c.plan(plan).status();
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.message().find("novel_cells"), std::string::npos) << bad;
  EXPECT_TRUE((*server)->stop().ok());
}

// Rehearsal on yesterday's map: save the live map by name, keep streaming, then read, export
// and plan on the saved one; names cannot escape the snapshot folder.
TEST_F(EndToEnd, NamedSnapshotsAreSavedListedAndReadBack) {
  const auto data_dir = (*dir_ / "snapshots-data").string();
  auto server = clients::ServerProcess::start(
      REGOLITH_SERVER_BINARY,
      {"--model", (*dir_ / "model").string(), "--map-origin", "-30,-30", "--map-size", "60,60",
       "--resolution", "0.5", "--data-dir", data_dir},
      (*dir_ / "snapshots-server").string());
  ASSERT_TRUE(server.ok()) << server.status();
  clients::RegolithClient c((*server)->address());
  ASSERT_TRUE(c.waitReady(10).ok());
  ASSERT_TRUE(c.stream(missionChunks("rover-snap", 3000)).ok());
  auto saved = c.saveSnapshot("yesterday", false);
  ASSERT_TRUE(saved.ok()) << saved.status();
  EXPECT_GT(saved->observed_cells(), 0u);
  EXPECT_EQ(c.saveSnapshot("yesterday", false).status().code(), absl::StatusCode::kAlreadyExists);
  for (const std::string& bad :
       std::vector<std::string>{"../escape", "", ".hidden", "a/b", std::string(65, 'x')}) {
    auto r = c.saveSnapshot(bad, true);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument) << "'" << bad << "'";
  }
  EXPECT_FALSE(fs::exists(fs::path(data_dir) / "escape.tif"));

  ASSERT_TRUE(c.stream(missionChunks("rover-snap-2")).ok());  // the live map moves on
  v1::GetMapRequest live, old;
  live.add_layers(v1::MAP_LAYER_OBSERVATION_COUNT);
  old = live;
  old.set_snapshot("yesterday");
  auto now = c.getMap(live);
  auto then = c.getMap(old);
  ASSERT_TRUE(now.ok() && then.ok()) << then.status();
  EXPECT_EQ(then->map_version(), saved->map_version());
  EXPECT_GT(now->map_version(), then->map_version());
  double live_sum = 0, old_sum = 0;
  for (float v : now->layers(0).values()) live_sum += v;
  for (float v : then->layers(0).values()) old_sum += v;
  EXPECT_GT(live_sum, old_sum);

  auto list = c.listSnapshots();
  ASSERT_TRUE(list.ok());
  ASSERT_EQ(list->snapshots_size(), 1);
  EXPECT_EQ(list->snapshots(0).name(), "yesterday");

  v1::PlanPathRequest plan;
  plan.mutable_start()->set_x_m(-20), plan.mutable_start()->set_y_m(-20);
  plan.mutable_goal()->set_x_m(20), plan.mutable_goal()->set_y_m(-15);
  plan.set_planner(v1::PLANNER_RRT_CONNECT);
  plan.set_time_budget_s(0.5);
  plan.set_snapshot("yesterday");
  auto route = c.plan(plan);
  ASSERT_TRUE(route.ok()) << route.status();
  EXPECT_EQ(route->map_version(), saved->map_version());
  plan.set_snapshot("tomorrow");
  EXPECT_EQ(c.plan(plan).status().code(), absl::StatusCode::kNotFound);
  v1::ExportMapRequest png;
  png.set_format(v1::EXPORT_FORMAT_PNG_ENTROPY);
  png.set_snapshot("yesterday");
  auto bytes = c.exportMap(png, (*dir_ / "yesterday.png").string());
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  EXPECT_GT(*bytes, 100u);
  EXPECT_TRUE((*server)->stop().ok());
}

TEST_F(EndToEnd, ARiskWeightSweepPlansEveryRouteOnOneMapVersion) {
  ASSERT_TRUE(client_->stream(missionChunks("rover-sweep", 3000)).ok());
  v1::PlanRoutesRequest sweep;
  auto* base = sweep.mutable_base();
  base->mutable_start()->set_x_m(-20), base->mutable_start()->set_y_m(-20);
  base->mutable_goal()->set_x_m(15), base->mutable_goal()->set_y_m(20);
  base->set_planner(v1::PLANNER_BIT_STAR);
  base->set_time_budget_s(0.5);
  for (double w : {0.0, 2.0, 8.0}) sweep.add_risk_weights(w);
  auto routes = client_->planRoutes(sweep);
  ASSERT_TRUE(routes.ok()) << routes.status();
  ASSERT_EQ(routes->routes_size(), 3);
  for (const auto& r : routes->routes()) {
    EXPECT_EQ(r.map_version(), routes->routes(0).map_version());
    EXPECT_TRUE(r.report().exact());
    EXPECT_GT(r.waypoints_size(), 1);
  }
  // The cost integral prices uncertainty by lambda: the same map, a higher lambda, a higher cost.
  EXPECT_GT(routes->routes(2).report().cost(), routes->routes(0).report().cost());
  sweep.clear_risk_weights();
  EXPECT_EQ(client_->planRoutes(sweep).status().code(), absl::StatusCode::kInvalidArgument);
  sweep.add_risk_weights(-1);
  auto bad = client_->planRoutes(sweep);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("risk_weights[0]"), std::string::npos) << bad.status();
}

TEST_F(EndToEnd, ExportsBringTheirLegendAndCategoryNamesWhenAsked) {
  const auto png = (*dir_ / "sidecars.png").string();
  v1::ExportMapRequest req;
  req.set_format(v1::EXPORT_FORMAT_PNG);
  req.set_with_sidecars(true);
  auto bytes = client_->exportMap(req, png);
  ASSERT_TRUE(bytes.ok()) << bytes.status();
  EXPECT_EQ(*bytes, fs::file_size(png));  // the export's own size, not the sidecar's
  ASSERT_TRUE(fs::exists(png + ".legend.json"));
  const auto legend = nlohmann::json::parse(std::ifstream(png + ".legend.json"));
  EXPECT_EQ(legend["kind"], "class");
  EXPECT_EQ(legend["classes"][1]["name"], "sand");

  const auto tif = (*dir_ / "sidecars.tif").string();
  req.set_format(v1::EXPORT_FORMAT_GEOTIFF);
  ASSERT_TRUE(client_->exportMap(req, tif).ok());
  std::stringstream aux;
  aux << std::ifstream(tif + ".aux.xml").rdbuf();
  EXPECT_NE(aux.str().find("<Category>sand</Category>"), std::string::npos) << aux.str();

  req.set_with_sidecars(false);  // the default: one file, as before
  const auto plain = (*dir_ / "plain.png").string();
  req.set_format(v1::EXPORT_FORMAT_PNG);
  ASSERT_TRUE(client_->exportMap(req, plain).ok());
  EXPECT_FALSE(fs::exists(plain + ".legend.json"));
}

TEST_F(EndToEnd, HealthAndReflectionAreOn) {
  auto health = client_->health();
  ASSERT_TRUE(health.ok()) << health.status();
  EXPECT_EQ(*health, grpc::health::v1::HealthCheckResponse::SERVING);
  auto services = client_->listServices();
  ASSERT_TRUE(services.ok()) << services.status();
  EXPECT_THAT(*services, ::testing::Contains("regolith.v1.TerrainAdvisor"));
  EXPECT_THAT(*services, ::testing::Contains("grpc.health.v1.Health"));
}

TEST_F(EndToEnd, BadPlanRequestsGetSpecificCodes) {
  v1::PlanPathRequest plan;
  plan.mutable_start()->set_x_m(0);
  plan.mutable_goal()->set_x_m(500);
  EXPECT_EQ(client_->plan(plan).status().code(), absl::StatusCode::kOutOfRange);
  plan.mutable_goal()->set_x_m(10);
  plan.set_risk_weight(-1);
  EXPECT_EQ(client_->plan(plan).status().code(), absl::StatusCode::kInvalidArgument);
  // A budget too small to find anything across the map: DEADLINE_EXCEEDED, saying which
  // planner and budget. (Some driven ground first: on a map of one price everywhere the
  // straight route is provably optimal and answered at once, whatever the budget.)
  ASSERT_TRUE(client_->stream(missionChunks("rover-starved")).ok());
  plan.set_risk_weight(0);
  plan.set_planner(v1::PLANNER_RRT_STAR);
  plan.set_time_budget_s(1e-6);
  plan.mutable_start()->set_x_m(-12), plan.mutable_start()->set_y_m(-29);  // across the track
  plan.mutable_goal()->set_x_m(-12), plan.mutable_goal()->set_y_m(29);
  auto starved = client_->plan(plan);
  EXPECT_EQ(starved.status().code(), absl::StatusCode::kDeadlineExceeded)
      << starved.status() << (starved.ok() ? starved->DebugString() : "");
  EXPECT_NE(starved.status().message().find("rrt*"), std::string::npos) << starved.status();
  v1::GetMapRequest map;
  map.mutable_region()->set_min_x_m(100);
  map.mutable_region()->set_min_y_m(100);
  map.mutable_region()->set_max_x_m(200);
  map.mutable_region()->set_max_y_m(200);
  EXPECT_EQ(client_->getMap(map).status().code(), absl::StatusCode::kOutOfRange);
}

}  // namespace
}  // namespace regolith

namespace regolith {
namespace {
namespace fs = std::filesystem;

// A small real study on simulated logs: two workers, every run recorded, a second invocation
// resumes without training anything, and the incumbent is a bundle the server could load.

}  // namespace
}  // namespace regolith
