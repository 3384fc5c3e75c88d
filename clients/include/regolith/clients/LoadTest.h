#pragma once
// `regolith loadtest`: N simulated rovers stream 18-channel telemetry (IMU + 4 wheels x speed,
// acceleration, effort) at 100 Hz to one server, in real time or as fast as they can, and
// measure what a rover sees: latency from the moment the chunk completing a window is sent to
// the moment its estimate arrives, dropped windows, throughput.

#include <iosfwd>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "nlohmann/json.hpp"
#include "regolith/clients/RegolithClient.h"

namespace regolith::clients {

struct LoadTestOptions {
  std::string server;     // host:port; empty: start a server on loopback
  std::string model_dir;  // for that server; empty: train the demo's model
  std::string work_dir = "loadtest-out";
  std::vector<int> rovers = {10};        // one run per count
  double seconds = 30;                   // telemetry each rover sends [s of log time]
  double speed = 1;                      // 1 = real time, 0 = as fast as possible
  int chunk_samples = 10;                // samples per chunk (10 = 100 ms at 100 Hz)
  double p99_target_ms = 200;            // for the "largest N" verdict
  std::vector<std::string> server_args;  // extra flags for a started server
  ConnectionOptions connection;          // token / TLS for --server
  // Simulated rovers fill the map they stream into; into a durable map (a server with
  // --data-dir) only when this says so (FailedPrecondition otherwise, before any telemetry).
  bool allow_durable_map = false;
};

// One run per rover count; the JSON has, per run, p50_ms, p90_ms, p99_ms, max_ms,
// dropped_windows, windows_per_s, samples_per_s, failed_streams, and the server's metrics,
// plus `largest_passing_rovers`.
absl::StatusOr<nlohmann::json> runLoadTest(const LoadTestOptions& options, std::ostream& progress);

}  // namespace regolith::clients
