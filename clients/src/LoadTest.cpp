#include "regolith/clients/LoadTest.h"

#include <algorithm>
#include <chrono>
#include <filesystem>
#include <iostream>

#include "FleetDriver.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "regolith/classifier/Training.h"
#include "regolith/clients/Demo.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/sim/Rover.h"
#include "regolith/sim/Site.h"

namespace regolith::clients {
namespace fs = std::filesystem;
namespace {

using Clock = std::chrono::steady_clock;
constexpr int kWheels = 4;

double percentile(std::vector<double>& v, double q) {
  if (v.empty()) return 0;
  const auto k =
      std::min(v.size() - 1, static_cast<std::size_t>(q * static_cast<double>(v.size())));
  std::nth_element(v.begin(), v.begin() + static_cast<std::ptrdiff_t>(k), v.end());
  return v[k];
}

// One simulated traverse cut to `seconds`, as chunks every rover streams.
struct FleetTelemetry {
  std::vector<v1::TelemetryChunk> chunks;
  std::vector<std::int64_t> last_ns;  // each chunk's last IMU time
  std::uint64_t samples_per_rover = 0;
};

absl::StatusOr<FleetTelemetry> fleetTelemetry(const LoadTestOptions& o) {
  sim::SiteOptions site_options;
  site_options.width_m = site_options.height_m = 120;
  auto site = sim::Site::generate(site_options);
  if (!site.ok()) return site.status();
  sim::RoverOptions rover;
  rover.wheels = kWheels;
  const auto log =
      sim::simulateTraverse(*site, {{-45, -45}, {45, -45}, {45, 45}, {-45, 45}, {-45, -40}}, rover);
  auto chunks = api::chunksFromRecording(log, "", kWheels, o.chunk_samples);
  if (!chunks.ok()) return chunks.status();
  FleetTelemetry t;
  const std::int64_t first_ns = log.time_ns.front();
  for (auto& c : *chunks) {
    const std::int64_t last = c.imu(c.imu_size() - 1).time_ns();
    if (static_cast<double>(last - first_ns) * 1e-9 > o.seconds) break;
    t.last_ns.push_back(last);
    // A sample is one time step of all 18 channels (an IMU and a joint reading).
    t.samples_per_rover += std::max(c.imu_size(), c.joints_size());
    t.chunks.push_back(std::move(c));
  }
  if (t.chunks.empty()) return absl::InvalidArgumentError("--seconds is shorter than one chunk");
  return t;
}

// A scratch server with the default model (trained first unless --model is given).
absl::StatusOr<std::unique_ptr<ServerProcess>> startScratchServer(const LoadTestOptions& o,
                                                                  const fs::path& work,
                                                                  std::ostream& progress) {
  std::string model_dir = o.model_dir;
  if (model_dir.empty()) {
    progress << "training the default model (1-D CNN + MC dropout, window 400, step 100)\n";
    SimulateOptions sim;
    sim.out_dir = (work / "train").string();
    sim.traverses = 4;
    std::ostringstream quiet;
    auto data = simulate(sim, quiet);
    if (!data.ok()) return data.status();
    model_dir = (work / "model").string();
    auto trained = classifier::trainBundle(
        defaultModelCommand((work / "train" / "logs").string(), model_dir, 6, 7), quiet);
    if (!trained.ok()) return trained.status();
  }
  std::vector<std::string> args = {"--model", model_dir,    "--map-origin",
                                   "-60,-60", "--map-size", "120,120"};
  args.insert(args.end(), o.server_args.begin(), o.server_args.end());
  auto started = ServerProcess::start(findServerBinary(), args, (work / "server").string());
  if (!started.ok()) return started.status();
  progress << "server on " << (*started)->address() << " (" << absl::StrJoin(args, " ") << ")\n";
  return started;
}

// `n` rovers at once (FleetDriver.h); their latencies, windows and failures, and the wall time
// from the first rover's start to the last one's end [s].
std::vector<RoverOutcome> driveFleet(int n, const LoadTestOptions& o, const std::string& address,
                                     const FleetTelemetry& t, double step_s, double& wall_s) {
  // Channels: a few rovers per HTTP/2 connection, as separate rovers would have their own.
  constexpr int kRoversPerChannel = 8;
  std::vector<std::unique_ptr<RegolithClient>> clients;
  for (int i = 0; i < (n + kRoversPerChannel - 1) / kRoversPerChannel; ++i) {
    ConnectionOptions own = o.connection;
    own.own_connection = true;
    clients.push_back(std::make_unique<RegolithClient>(address, own));
  }
  FleetSchedule schedule;
  schedule.chunks = &t.chunks;
  schedule.last_ns = &t.last_ns;
  schedule.speed = o.speed;
  schedule.start = Clock::now() + std::chrono::milliseconds(200);
  // Independent rovers: start times spread evenly over one window step, so their windows
  // complete at different moments (as rovers that set out at different times would).
  schedule.spread =
      std::chrono::microseconds(o.speed > 0 ? static_cast<std::int64_t>(step_s * 1e6) : 0);
  std::vector<RegolithClient*> channels;
  for (auto& c : clients) channels.push_back(c.get());
  auto outcomes = driveRovers(n, channels, schedule);
  wall_s = std::chrono::duration<double>(Clock::now() - schedule.start).count();
  return outcomes;
}

// One fleet size's figures, judged against the reference rover and the p99 target.
nlohmann::json fleetRun(int n, const LoadTestOptions& o, const std::vector<RoverOutcome>& outcomes,
                        std::uint64_t reference_windows, std::uint64_t samples_per_rover,
                        double wall_s) {
  std::vector<double> latencies;
  std::uint64_t windows = 0, dropped = 0, failed = 0;
  for (const auto& r : outcomes) {
    latencies.insert(latencies.end(), r.latencies_ms.begin(), r.latencies_ms.end());
    windows += r.windows;
    dropped += r.gaps + (r.windows < reference_windows ? reference_windows - r.windows : 0);
    if (!r.status.ok()) ++failed;
  }
  nlohmann::json run = {
      {"rovers", n},
      {"seconds", o.seconds},
      {"speed", o.speed},
      {"wall_s", wall_s},
      {"windows", windows},
      {"expected_windows", reference_windows * static_cast<std::uint64_t>(n)},
      {"dropped_windows", dropped},
      {"failed_streams", failed},
      {"p50_ms", percentile(latencies, 0.50)},
      {"p90_ms", percentile(latencies, 0.90)},
      {"p99_ms", percentile(latencies, 0.99)},
      {"max_ms", latencies.empty() ? 0.0 : *std::max_element(latencies.begin(), latencies.end())},
      {"windows_per_s", static_cast<double>(windows) / wall_s},
      {"samples_per_s", static_cast<double>(samples_per_rover) * n / wall_s},
  };
  for (const auto& r : outcomes) {
    if (!r.status.ok()) {
      run["first_error"] = r.status.ToString();
      break;
    }
  }
  run["pass"] = dropped == 0 && failed == 0 && run["p99_ms"].get<double>() < o.p99_target_ms;
  return run;
}

// The server's own view of the run (latency, batching, queue, map size), when it answers.
void addServerFigures(RegolithClient& client, nlohmann::json& run) {
  if (auto m = client.metrics(); m.ok()) {
    run["server"] = {{"latency_p99_ms", m->latency_p99_ms()},
                     {"mean_batch_windows", m->mean_batch_windows()},
                     {"queue_full_waits", m->queue_full_waits()},
                     {"inference_threads", m->inference_threads()},
                     {"map_bytes", m->map_bytes()}};
  }
}

void printRun(const nlohmann::json& run, std::ostream& progress) {
  progress << absl::StrFormat(
      "p50 %.1f ms, p99 %.1f ms, max %.1f ms, %d windows (%d dropped, %d failed streams), "
      "%.0f windows/s, %.0f samples/s -> %s\n",
      run["p50_ms"].get<double>(), run["p99_ms"].get<double>(), run["max_ms"].get<double>(),
      run["windows"].get<std::uint64_t>(), run["dropped_windows"].get<std::uint64_t>(),
      run["failed_streams"].get<std::uint64_t>(), run["windows_per_s"].get<double>(),
      run["samples_per_s"].get<double>(), run["pass"].get<bool>() ? "pass" : "FAIL");
}

}  // namespace

absl::StatusOr<nlohmann::json> runLoadTest(const LoadTestOptions& o, std::ostream& progress) {
  if (o.rovers.empty() || *std::min_element(o.rovers.begin(), o.rovers.end()) < 1)
    return absl::InvalidArgumentError("--rovers: one or more counts >= 1");
  if (!(o.seconds > 0)) return absl::InvalidArgumentError("--seconds must be > 0");
  if (o.chunk_samples < 1) return absl::InvalidArgumentError("--chunk must be >= 1");
  const fs::path work(o.work_dir);
  fs::create_directories(work);
  auto telemetry = fleetTelemetry(o);
  if (!telemetry.ok()) return telemetry.status();
  progress << absl::StrFormat("telemetry: %.0f s per rover, %d chunks of %d samples, 18 channels\n",
                              o.seconds, telemetry->chunks.size(), o.chunk_samples);
  std::unique_ptr<ServerProcess> server;
  std::string address = o.server;
  if (address.empty()) {
    auto started = startScratchServer(o, work, progress);
    if (!started.ok()) return started.status();
    server = std::move(*started);
    address = server->address();
  }
  RegolithClient client(address, o.connection);
  if (auto s = client.waitReady(30); !s.ok()) return s;
  auto info = client.info();
  if (!info.ok()) return info.status();
  if (!server && info->map().durable() && !o.allow_durable_map) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the server at ", address,
        " keeps its map on disk (--data-dir): simulated rovers would stay in it for good. "
        "Point the load test at a scratch server, leave out --server to start one, or pass "
        "--into-durable-map"));
  }
  const double step_s =
      info->model().step_samples() / std::max(1.0, info->model().sample_rate_hz());
  progress << absl::StrFormat("model %s: window %d, step %d samples (%.2f s)\n",
                              info->model().name(), info->model().window_samples(),
                              info->model().step_samples(), step_s);

  // Reference: what one rover alone gets for this telemetry, as fast as possible.
  FleetSchedule alone;
  alone.chunks = &telemetry->chunks;
  alone.last_ns = &telemetry->last_ns;
  alone.speed = 0;
  alone.name_prefix = "loadtest-reference-";
  const auto reference = driveRovers(1, {&client}, alone).front();
  if (!reference.status.ok()) return reference.status;
  progress << "reference stream: " << reference.windows << " windows per rover\n";

  nlohmann::json runs = nlohmann::json::array();
  int largest_passing = 0;
  for (const int n : o.rovers) {
    progress << absl::StrFormat("%d rovers, %s ... ", n,
                                o.speed > 0 ? absl::StrFormat("%.3gx real time", o.speed)
                                            : std::string("as fast as possible"));
    progress.flush();
    double wall_s = 0;
    const auto outcomes = driveFleet(n, o, address, *telemetry, step_s, wall_s);
    auto run = fleetRun(n, o, outcomes, reference.windows, telemetry->samples_per_rover, wall_s);
    if (run["pass"].get<bool>()) largest_passing = std::max(largest_passing, n);
    addServerFigures(client, run);
    printRun(run, progress);
    runs.push_back(std::move(run));
  }
  nlohmann::json result = {{"runs", runs},
                           {"p99_target_ms", o.p99_target_ms},
                           {"largest_passing_rovers", largest_passing},
                           {"reference_windows_per_rover", reference.windows},
                           {"server", address}};
  // The last run's headline figures at the top level, for scripts.
  for (const char* k : {"p50_ms", "p99_ms", "dropped_windows", "windows_per_s", "samples_per_s"})
    result[k] = runs.back()[k];
  if (server) {
    if (auto s = server->stop(); !s.ok()) progress << "stopping the server: " << s.status() << "\n";
  }
  return result;
}

}  // namespace regolith::clients
