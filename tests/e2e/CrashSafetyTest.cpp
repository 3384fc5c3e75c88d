// Crash safety: SIGKILL at seeded random moments while several rovers stream, and a full store.
// Every estimate a client received is in the store after the restart, the file is never corrupt.
#include <gtest/gtest.h>
#include <sqlite3.h>

#include <cstdio>
#include <cstdlib>
#include <filesystem>
#include <mutex>
#include <random>
#include <set>
#include <thread>

#include "E2eSupport.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/mapping/MapStore.h"
#include "regolith/sim/Rover.h"
#include "regolith/sim/Site.h"

namespace regolith {
namespace {
namespace fs = std::filesystem;

struct Fixture {
  fs::path dir;
  std::string model;
  telemetry::Recording mission;
};

Fixture& fixture() {
  static Fixture* f = [] {
    auto* f = new Fixture;
    f->dir = e2e::freshDir("crash");
    f->model = (f->dir / "model").string();
    EXPECT_TRUE(e2e::trainSmallModel(f->dir, f->model).ok());
    f->mission = e2e::missionLog();
    return f;
  }();
  return *f;
}

// (rover, window end) of every stored observation, read with SQLite itself.
std::set<std::pair<std::string, std::int64_t>> storedKeys(const fs::path& db_path) {
  std::set<std::pair<std::string, std::int64_t>> keys;
  sqlite3* db = nullptr;
  EXPECT_EQ(sqlite3_open_v2(db_path.c_str(), &db, SQLITE_OPEN_READONLY, nullptr), SQLITE_OK);
  sqlite3_stmt* s = nullptr;
  sqlite3_prepare_v2(db, "SELECT rover_id, end_time_ns FROM observations", -1, &s, nullptr);
  while (sqlite3_step(s) == SQLITE_ROW) {
    keys.emplace(reinterpret_cast<const char*>(sqlite3_column_text(s, 0)),
                 sqlite3_column_int64(s, 1));
  }
  sqlite3_finalize(s);
  sqlite3_close(db);
  return keys;
}

TEST(CrashSafety, SigkillAtRandomMomentsLosesNoAcknowledgedEstimate) {
  auto& f = fixture();
  const auto data = f.dir / "kill-data";
  const std::vector<std::string> args = {"--model",    f.model, "--map-origin", "-30,-30",
                                         "--map-size", "60,60", "--data-dir",   data.string()};
  std::mt19937 rng(20261214);  // seeded: the same kill moments on every run
  std::uniform_int_distribution<int> delay_ms(300, 1500);
  // $REGOLITH_CRASH_KILLS runs a longer campaign (SECURITY.md); CI uses 6.
  constexpr int kRovers = 4;
  const char* kills_env = std::getenv("REGOLITH_CRASH_KILLS");
  const int kKills = kills_env ? std::max(1, std::atoi(kills_env)) : 6;
  std::mutex m;
  std::set<std::pair<std::string, std::int64_t>> acknowledged;
  int survived = 0;
  for (int round = 0; round < kKills; ++round) {
    auto server = clients::ServerProcess::start(
        REGOLITH_SERVER_BINARY, args, (f.dir / ("kill-server-" + std::to_string(round))).string());
    ASSERT_TRUE(server.ok()) << server.status();
    std::vector<std::thread> rovers;
    for (int r = 0; r < kRovers; ++r) {
      rovers.emplace_back([&, r] {
        clients::RegolithClient c((*server)->address(), /*own_connection=*/true);
        if (!c.waitReady(10).ok()) return;
        // Each round a rover drives the mission later in time, so every window is new.
        telemetry::Recording log = f.mission;
        for (auto& t : log.time_ns) t += static_cast<std::int64_t>(round) * 1'000'000'000'000;
        const std::string id = "rover-" + std::to_string(r);
        auto chunks = *api::chunksFromRecording(log, id, 4, 50);
        (void)c.stream(chunks, {30.0}, [&](const v1::TerrainEstimate& e) {
          if (e.fused_cells() == 0) return;
          std::lock_guard lock(m);
          acknowledged.emplace(id, e.span().end_ns());
        });
      });
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(delay_ms(rng)));
    (*server)->kill9();
    for (auto& t : rovers) t.join();
    ++survived;

    // The file is sound and holds every estimate any client was told about.
    auto store = mapping::MapStore::open((data / "map.sqlite").string());
    ASSERT_TRUE(store.ok()) << store.status();
    EXPECT_EQ(*(*store)->integrityCheck(), "ok") << "after kill " << round;
    store->reset();
    const auto stored = storedKeys(data / "map.sqlite");
    std::lock_guard lock(m);
    for (const auto& key : acknowledged) {
      EXPECT_TRUE(stored.count(key)) << "lost " << key.first << " @ " << key.second;
    }
  }
  EXPECT_EQ(survived, kKills);
  std::printf("%d kills, %zu acknowledged estimates, all in the store\n", survived,
              acknowledged.size());
  EXPECT_GT(acknowledged.size(), 20u) << "the kills came too early to test anything";
  // And the server starts on the survivor's store, map rebuilt.
  auto server = clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args,
                                              (f.dir / "kill-server-final").string());
  ASSERT_TRUE(server.ok()) << server.status();
  clients::RegolithClient c((*server)->address());
  ASSERT_TRUE(c.waitReady(10).ok());
  auto info = c.info();
  ASSERT_TRUE(info.ok());
  EXPECT_GT(info->map().observed_cells(), 0u);
  EXPECT_TRUE((*server)->stop().ok());
}

TEST(CrashSafety, AFullStoreRefusesNewEstimatesAndKeepsTheOldOnes) {
  auto& f = fixture();
  const auto data = f.dir / "full-data";
  // A cap of 0.1 MB: the mission's estimates do not all fit.
  const std::vector<std::string> args = {"--model",        f.model, "--map-origin", "-30,-30",
                                         "--map-size",     "60,60", "--data-dir",   data.string(),
                                         "--max-store-mb", "0.1"};
  auto server =
      clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args, (f.dir / "full-server").string());
  ASSERT_TRUE(server.ok()) << server.status();
  clients::RegolithClient c((*server)->address());
  ASSERT_TRUE(c.waitReady(10).ok());
  int acknowledged = 0;
  telemetry::Recording log = f.mission;
  std::vector<v1::TelemetryChunk> chunks;
  // Three seconds between missions: the drive back to the start (~52 m) stays under the
  // server's pose-speed limit, and the pause under its 5-s outage limit.
  const std::int64_t span =
      f.mission.time_ns.back() - f.mission.time_ns.front() + 3'000'000'000;
  for (int k = 0; k < 4; ++k) {  // four missions back to back in one stream
    if (k > 0) {
      for (auto& t : log.time_ns) t += span;
    }
    auto more = *api::chunksFromRecording(log, "filler", 4, 50);
    for (auto& ch : more) {
      ch.clear_sequence();
      if (!chunks.empty()) ch.clear_rover_id();
      chunks.push_back(std::move(ch));
    }
  }
  auto streamed = c.stream(
      chunks, {}, [&](const v1::TerrainEstimate& e) { acknowledged += e.fused_cells() > 0; });
  ASSERT_FALSE(streamed.ok()) << "the cap was never reached";
  EXPECT_EQ(streamed.status().code(), absl::StatusCode::kResourceExhausted) << streamed.status();
  EXPECT_NE(streamed.status().message().find("full"), std::string::npos) << streamed.status();
  // The server still answers reads, and a new stream is refused the same way, not crashed.
  auto info = c.info();
  ASSERT_TRUE(info.ok()) << info.status();
  auto again = c.stream(chunks);
  EXPECT_EQ(again.status().code(), absl::StatusCode::kResourceExhausted) << again.status();
  const auto before_restart = info->map().observed_cells();
  ASSERT_TRUE((*server)->stop().ok());
  // Everything acknowledged is there after a restart, and the map is what it was.
  EXPECT_GE(static_cast<int>(storedKeys(data / "map.sqlite").size()), acknowledged);
  auto restarted = clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args,
                                                 (f.dir / "full-server-2").string());
  ASSERT_TRUE(restarted.ok()) << restarted.status();
  clients::RegolithClient c2((*restarted)->address());
  ASSERT_TRUE(c2.waitReady(10).ok());
  auto info2 = c2.info();
  ASSERT_TRUE(info2.ok());
  EXPECT_EQ(info2->map().observed_cells(), before_restart);
  EXPECT_TRUE((*restarted)->stop().ok());
}

}  // namespace
}  // namespace regolith
