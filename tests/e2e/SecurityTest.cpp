// End to end: bearer tokens and roles on every RPC, the configured limits, TLS and mutual TLS.
#include <gtest/gtest.h>

#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <functional>
#include <map>
#include <thread>

#include "E2eSupport.h"
#include "grpc/health/v1/health.grpc.pb.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/server/Auth.h"
#include "regolith/sim/Rover.h"
#include "regolith/sim/Site.h"
#include "regolith/telemetry/Recording.h"

namespace regolith {
namespace {
namespace fs = std::filesystem;
using server::Rpc;

constexpr const char* kRoverToken = "rover-secret-0123456789";
constexpr const char* kOperatorToken = "operator-secret-0123456789";
constexpr const char* kAdminToken = "admin-secret-0123456789";
constexpr const char* kFleetToken = "fleet-secret-0123456789";  // rover role, default limit

class Security : public e2e::ServerSuite<Security> {
 protected:
  static void SetUpTestSuite() {
    dir_ = new fs::path(e2e::freshDir("sec"));
    ASSERT_TRUE(e2e::trainSmallModel(*dir_, (*dir_ / "models" / "cnn").string()).ok());
    std::ofstream(*dir_ / "tokens.yaml")
        << "tokens:\n"
        << "  - {name: rover-1, sha256: " << server::sha256Hex(kRoverToken)
        << ", roles: [rover], max_streams: 1}\n"
        << "  - {name: ops, sha256: " << server::sha256Hex(kOperatorToken)
        << ", roles: [operator]}\n"
        << "  - {name: admin, sha256: " << server::sha256Hex(kAdminToken) << ", roles: [admin]}\n"
        << "  - {name: fleet, sha256: " << server::sha256Hex(kFleetToken) << ", roles: [rover]}\n";
    startServer({"--model-dir", (*dir_ / "models").string(), "--model", "cnn", "--map-origin",
                 "-30,-30", "--map-size", "60,60", "--data-dir", (*dir_ / "data").string(),
                 "--tokens", (*dir_ / "tokens.yaml").string(), "--max-region-cells", "10000",
                 "--max-plan-seconds", "5", "--max-message-bytes", "65536"});
    mission_ = new telemetry::Recording(e2e::missionLog());
  }

  static clients::RegolithClient as(const std::string& token) {
    clients::ConnectionOptions o;
    o.token = token;
    return clients::RegolithClient(server_->address(), o);
  }

  // One call of `rpc` with valid arguments, as `token`; the status code it gets.
  static absl::StatusCode call(Rpc rpc, const std::string& token) {
    auto c = as(token);
    switch (rpc) {
      case Rpc::kStreamTelemetry: {
        grpc::ClientContext ctx;
        c.authorize(ctx);
        auto rw = c.stub().StreamTelemetry(&ctx);
        rw->WritesDone();
        return clients::fromGrpc(rw->Finish()).code();
      }
      case Rpc::kGetServerInfo:
        return c.info().status().code();
      case Rpc::kGetMap: {
        v1::GetMapRequest r;
        r.mutable_region()->set_min_x_m(-5);
        r.mutable_region()->set_min_y_m(-5);
        r.mutable_region()->set_max_x_m(5);
        r.mutable_region()->set_max_y_m(5);
        return c.getMap(r).status().code();
      }
      case Rpc::kGetMapTile:
        return c.getMapTile(v1::GetMapTileRequest()).status().code();
      case Rpc::kWatchMap:
        return c
            .watchMap(
                v1::WatchMapRequest(), [](const v1::MapUpdate&) { return false; }, 5)
            .code();
      case Rpc::kExportMap: {
        v1::ExportMapRequest r;
        r.set_format(v1::EXPORT_FORMAT_PNG);
        r.mutable_region()->set_min_x_m(-5);
        r.mutable_region()->set_min_y_m(-5);
        r.mutable_region()->set_max_x_m(5);
        r.mutable_region()->set_max_y_m(5);
        return c.exportMap(r, (*dir_ / "export.png").string()).status().code();
      }
      case Rpc::kPlanPath:
      case Rpc::kPlanRoutes: {
        v1::PlanPathRequest r;
        r.mutable_start()->set_x_m(-5);
        r.mutable_goal()->set_x_m(5);
        r.set_planner(v1::PLANNER_RRT_CONNECT);
        r.set_time_budget_s(0.2);
        if (rpc == Rpc::kPlanPath) return c.plan(r).status().code();
        v1::PlanRoutesRequest routes;
        *routes.mutable_base() = r;
        routes.add_risk_weights(0);
        return c.planRoutes(routes).status().code();
      }
      case Rpc::kListSnapshots:
        return c.listSnapshots().status().code();
      case Rpc::kListModels:
        return c.listModels().status().code();
      case Rpc::kGetMetrics:
        return c.metrics().status().code();
      case Rpc::kLoadModel:
        return c.loadModel("cnn").status().code();
      case Rpc::kResetMap:
        return c.resetMap().status().code();
      case Rpc::kSaveSnapshot:
        return c.saveSnapshot("sec-test", /*overwrite=*/true).status().code();
      case Rpc::kWatchFleet:
        return c
            .watchFleet(
                v1::WatchFleetRequest(), [](const v1::FleetUpdate&) { return false; }, 5)
            .code();
    }
    return absl::StatusCode::kUnknown;
  }
};

// How much a server's resident memory may grow over the hostile streams [kB]. AddressSanitizer
// keeps freed memory in quarantine (256 MB by default), so its builds get that much more.
#if defined(__SANITIZE_ADDRESS__)
constexpr long kMaxGrowthKb = (100 + 256) * 1024;
#else
constexpr long kMaxGrowthKb = 100 * 1024;
#endif

// Resident memory of a process [kB], from /proc.
long residentKb(pid_t pid) {
  std::ifstream in("/proc/" + std::to_string(pid) + "/status");
  std::string line;
  while (std::getline(in, line)) {
    if (line.rfind("VmRSS:", 0) == 0) return std::stol(line.substr(6));
  }
  return -1;
}

TEST_F(Security, EveryRpcChecksTheTokenAndItsRoles) {
  const std::map<std::string, int> roles = {
      {kRoverToken, static_cast<int>(server::Role::kRover)},
      {kOperatorToken, static_cast<int>(server::Role::kOperator)},
      {kAdminToken, static_cast<int>(server::Role::kAdmin)}};
  for (int r = 0; r <= static_cast<int>(Rpc::kWatchFleet); ++r) {
    const auto rpc = static_cast<Rpc>(r);
    SCOPED_TRACE(server::rpcName(rpc));
    EXPECT_EQ(call(rpc, ""), absl::StatusCode::kUnauthenticated);
    EXPECT_EQ(call(rpc, "not-a-known-token"), absl::StatusCode::kUnauthenticated);
    for (const auto& [token, role] : roles) {
      SCOPED_TRACE(token);
      const auto code = call(rpc, token);
      if (server::rolesAllowed(rpc) & role) {
        EXPECT_EQ(code, absl::StatusCode::kOk);
      } else {
        EXPECT_EQ(code, absl::StatusCode::kPermissionDenied);
      }
    }
  }
  // The table itself: rovers stream, operators read and plan, admins also change things.
  EXPECT_EQ(server::rolesAllowed(Rpc::kStreamTelemetry), static_cast<int>(server::Role::kRover));
  EXPECT_FALSE(server::rolesAllowed(Rpc::kResetMap) & static_cast<int>(server::Role::kOperator));
  EXPECT_TRUE(server::rolesAllowed(Rpc::kExportMap) & static_cast<int>(server::Role::kAdmin));
}

TEST_F(Security, LimitsAreEnforcedWithResourceExhausted) {
  auto ops = as(kOperatorToken);
  // The whole 120 x 120 map is over the 10 000-cell limit.
  auto whole = ops.getMap(v1::GetMapRequest());
  EXPECT_EQ(whole.status().code(), absl::StatusCode::kResourceExhausted) << whole.status();
  EXPECT_NE(whole.status().message().find("10000"), std::string::npos) << whole.status();
  v1::ExportMapRequest e;
  e.set_format(v1::EXPORT_FORMAT_GEOTIFF);
  EXPECT_EQ(ops.exportMap(e, (*dir_ / "all.tif").string()).status().code(),
            absl::StatusCode::kResourceExhausted);
  v1::PlanPathRequest plan;
  plan.mutable_start()->set_x_m(-5);
  plan.mutable_goal()->set_x_m(5);
  plan.set_time_budget_s(10);
  EXPECT_EQ(ops.plan(plan).status().code(), absl::StatusCode::kResourceExhausted);
  v1::PlanRoutesRequest routes;
  *routes.mutable_base() = plan;
  routes.mutable_base()->set_time_budget_s(2);
  for (double w : {0, 1, 2}) routes.add_risk_weights(w);  // 3 x 2 s > 5 s
  EXPECT_EQ(ops.planRoutes(routes).status().code(), absl::StatusCode::kResourceExhausted);

  // One stream per rover token: a second is refused while the first is open.
  auto rover = as(kRoverToken);
  grpc::ClientContext first_ctx;
  rover.authorize(first_ctx);
  auto first = rover.stub().StreamTelemetry(&first_ctx);
  v1::TelemetryChunk hello;
  hello.set_rover_id("rover-1");
  ASSERT_TRUE(first->Write(hello));
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  {
    grpc::ClientContext ctx;
    rover.authorize(ctx);
    auto second = rover.stub().StreamTelemetry(&ctx);
    second->WritesDone();
    EXPECT_EQ(clients::fromGrpc(second->Finish()).code(), absl::StatusCode::kResourceExhausted);
  }
  // An oversized chunk (over --max-message-bytes) ends that stream, not the server.
  v1::TelemetryChunk huge;
  for (int i = 0; i < 3000; ++i) {
    auto* imu = huge.add_imu();
    imu->set_time_ns(i + 1);
    imu->set_angular_velocity_x_rad_s(0.1);
    imu->set_linear_acceleration_z_m_s2(9.81);
  }
  ASSERT_GT(huge.ByteSizeLong(), 65536u);
  first->Write(huge);
  EXPECT_EQ(clients::fromGrpc(first->Finish()).code(), absl::StatusCode::kResourceExhausted);
  std::this_thread::sleep_for(std::chrono::milliseconds(200));
  EXPECT_EQ(call(Rpc::kStreamTelemetry, kRoverToken), absl::StatusCode::kOk)
      << "the rover's slot was not given back";

  // Names cannot leave their directories.
  auto admin = as(kAdminToken);
  EXPECT_EQ(admin.saveSnapshot("../escape", false).status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(admin.loadModel("../models/cnn").status().code(), absl::StatusCode::kInvalidArgument);
}

// An adversarial client: every malformed or hostile stream gets its own specific status, while
// a well-behaved rover streaming at the same time gets every estimate; the server stays up and
// its memory bounded.
TEST_F(Security, HostileStreamsGetSpecificStatusesAndHurtNobodyElse) {
  auto good_chunks = *api::chunksFromRecording(*mission_, "good-rover", 4, 50);
  auto reference = as(kFleetToken).stream(good_chunks);
  ASSERT_TRUE(reference.ok()) << reference.status();
  const long rss_before = residentKb(server_->pid());

  std::atomic<bool> hostile_done{false};
  absl::StatusOr<std::vector<v1::TerrainEstimate>> good = absl::UnknownError("not run");
  std::thread good_rover([&] {
    // Slowed to real time x 20, so it overlaps with the hostile streams.
    good = as(kFleetToken).stream(good_chunks, {20.0});
  });

  // Each case: chunks to send, then the code the stream must end with.
  const auto sample = [](std::int64_t t) {
    v1::TelemetryChunk c;
    auto* imu = c.add_imu();
    imu->set_time_ns(t);
    imu->set_linear_acceleration_z_m_s2(9.8);
    auto* j = c.add_joints();
    j->set_time_ns(t);
    for (int w = 0; w < 4; ++w) j->add_wheels()->set_speed_rad_s(1);
    return c;
  };
  struct Case {
    std::string name;
    std::vector<v1::TelemetryChunk> chunks;
    absl::StatusCode expected;
  };
  std::vector<Case> cases;
  {
    auto c = sample(1000);
    c.set_rover_id("nan");
    c.mutable_imu(0)->set_angular_velocity_x_rad_s(std::nan(""));
    cases.push_back({"NaN", {c}, absl::StatusCode::kInvalidArgument});
  }
  {
    auto c = sample(1000);
    c.set_rover_id("inf");
    c.mutable_joints(0)->mutable_wheels(2)->set_effort_nm(INFINITY);
    cases.push_back({"Inf", {c}, absl::StatusCode::kInvalidArgument});
  }
  {
    auto a = sample(1000), b = sample(INT64_MAX - 1);
    a.set_rover_id("huge-time");
    cases.push_back({"huge timestamp jump", {a, b}, absl::StatusCode::kInvalidArgument});
  }
  {
    auto a = sample(INT64_MIN + 1), b = sample(INT64_MAX);
    a.set_rover_id("extreme-times");
    cases.push_back(
        {"timestamps at both ends of int64", {a, b}, absl::StatusCode::kInvalidArgument});
  }
  {
    auto a = sample(2'000'000'000), b = sample(1'000'000'000);
    a.set_rover_id("reversal");
    cases.push_back({"time reversal", {a, b}, absl::StatusCode::kInvalidArgument});
  }
  {
    auto c = sample(1000);
    c.set_rover_id("three-wheels");
    c.mutable_joints(0)->mutable_wheels()->RemoveLast();
    cases.push_back({"wrong channel count", {c}, absl::StatusCode::kInvalidArgument});
  }
  {
    // 1 GHz: a thousand samples within a microsecond are fine (they are resampled)...
    v1::TelemetryChunk c;
    c.set_rover_id("fast");
    for (int i = 1; i <= 1000; ++i) {
      c.add_imu()->set_time_ns(i);
      auto* j = c.add_joints();
      j->set_time_ns(i);
      for (int w = 0; w < 4; ++w) j->add_wheels();
    }
    cases.push_back({"absurdly high rate", {c}, absl::StatusCode::kOk});
    // ... one sample a minute is an outage, not a rate.
    auto a = sample(1'000'000'000), b = sample(61'000'000'000);
    a.set_rover_id("slow");
    cases.push_back({"absurdly low rate", {a, b}, absl::StatusCode::kInvalidArgument});
  }
  {
    v1::TelemetryChunk imu_only;
    imu_only.set_rover_id("no-joints");
    for (int i = 0; i < 800; ++i) imu_only.add_imu()->set_time_ns(1'000'000 + i * 10'000'000LL);
    cases.push_back({"one stream missing", {imu_only}, absl::StatusCode::kInvalidArgument});
  }
  {
    auto a = sample(1000), b = sample(2000);
    a.set_rover_id("a");
    b.set_rover_id("b");
    cases.push_back({"rover id changes", {a, b}, absl::StatusCode::kInvalidArgument});
  }
  {
    v1::TelemetryChunk c;
    cases.push_back({"no rover id", {c}, absl::StatusCode::kInvalidArgument});
  }
  {
    auto a = sample(1000), b = sample(2000);
    a.set_rover_id("seq");
    a.set_sequence(1);
    b.set_sequence(5);
    cases.push_back({"sequence gap", {a, b}, absl::StatusCode::kInvalidArgument});
  }
  {
    std::vector<v1::TelemetryChunk> empties(5000);
    empties[0].set_rover_id("empty-flood");
    cases.push_back({"5000 empty chunks", empties, absl::StatusCode::kOk});
  }
  cases.push_back({"half-closed at once", {}, absl::StatusCode::kOk});
  {
    v1::TelemetryChunk huge;
    huge.set_rover_id("huge");
    for (int i = 0; i < 3000; ++i) {
      auto* imu = huge.add_imu();
      imu->set_time_ns(i + 1);
      imu->set_angular_velocity_x_rad_s(0.1);
      imu->set_linear_acceleration_z_m_s2(9.81);
    }
    cases.push_back({"oversized chunk", {huge}, absl::StatusCode::kResourceExhausted});
  }
  auto hostile = as(kFleetToken);
  for (const auto& c : cases) {
    SCOPED_TRACE(c.name);
    grpc::ClientContext ctx;
    hostile.authorize(ctx);
    auto rw = hostile.stub().StreamTelemetry(&ctx);
    for (const auto& chunk : c.chunks) {
      if (!rw->Write(chunk)) break;
    }
    rw->WritesDone();
    v1::TerrainEstimate ignored;
    while (rw->Read(&ignored)) {
    }
    const auto status = clients::fromGrpc(rw->Finish());
    EXPECT_EQ(status.code(), c.expected) << status;
    if (c.expected == absl::StatusCode::kInvalidArgument) {
      EXPECT_FALSE(status.message().empty());  // names the field
    }
  }
  // Abrupt disconnects: streams cut mid-telemetry, without a goodbye.
  for (int i = 0; i < 20; ++i) {
    grpc::ClientContext ctx;
    hostile.authorize(ctx);
    auto rw = hostile.stub().StreamTelemetry(&ctx);
    for (std::size_t k = 0; k < 20 && k < good_chunks.size(); ++k) rw->Write(good_chunks[k]);
    ctx.TryCancel();
    (void)rw->Finish();
  }
  hostile_done = true;
  good_rover.join();
  ASSERT_TRUE(good.ok()) << good.status();
  EXPECT_EQ(good->size(), reference->size()) << "a hostile client cost a good rover windows";
  for (std::size_t i = 0; i < good->size(); ++i) EXPECT_EQ((*good)[i].window_index(), i);

  auto health = as("").health();
  ASSERT_TRUE(health.ok()) << health.status();
  EXPECT_EQ(*health, grpc::health::v1::HealthCheckResponse::SERVING);
  auto metrics = as(kOperatorToken).metrics();
  ASSERT_TRUE(metrics.ok());
  for (int i = 0; i < 50 && metrics->active_streams() > 0; ++i) {
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
    metrics = as(kOperatorToken).metrics();
  }
  EXPECT_EQ(metrics->active_streams(), 0u);
  const long rss_after = residentKb(server_->pid());
  EXPECT_LT(rss_after - rss_before, kMaxGrowthKb)
      << "server memory grew by " << (rss_after - rss_before) << " kB";
}

TEST(Tls, MutualTlsAdmitsOnlyClientsWithACertificate) {
  const auto dir = e2e::freshDir("tls");
  const std::string script = std::string(REGOLITH_SOURCE_DIR) + "/scripts/make_dev_certs.sh";
  ASSERT_EQ(
      std::system(("bash " + script + " " + (dir / "certs").string() + " > /dev/null").c_str()), 0);
  const std::string model = (dir / "model").string();
  ASSERT_TRUE(e2e::trainSmallModel(dir, model).ok());
  const auto certs = dir / "certs";
  auto s = clients::ServerProcess::start(
      REGOLITH_SERVER_BINARY,
      {"--model", model, "--tls-cert", (certs / "server.crt").string(), "--tls-key",
       (certs / "server.key").string(), "--tls-client-ca", (certs / "ca.crt").string()},
      (dir / "server").string());
  ASSERT_TRUE(s.ok()) << s.status();
  const std::string address = "localhost:" + std::to_string((*s)->port());

  clients::ConnectionOptions mtls;
  mtls.tls_ca_file = (certs / "ca.crt").string();
  mtls.tls_cert_file = (certs / "client.crt").string();
  mtls.tls_key_file = (certs / "client.key").string();
  clients::RegolithClient good(address, mtls);
  ASSERT_TRUE(good.waitReady(10).ok());
  auto info = good.info();
  ASSERT_TRUE(info.ok()) << info.status();

  clients::ConnectionOptions no_cert = mtls;
  no_cert.tls_cert_file.clear();
  no_cert.tls_key_file.clear();
  EXPECT_FALSE(clients::RegolithClient(address, no_cert).info(3).ok());
  EXPECT_FALSE(clients::RegolithClient(address).info(3).ok());  // plaintext
  clients::ConnectionOptions missing = mtls;
  missing.tls_ca_file = (dir / "nope.crt").string();
  EXPECT_EQ(clients::RegolithClient(address, missing).info(3).status().code(),
            absl::StatusCode::kNotFound);
  EXPECT_TRUE((*s)->stop().ok());
  fs::remove_all(dir);
}

}  // namespace
}  // namespace regolith
