#pragma once
// The load test's rovers on gRPC's callback API: every rover is a stream reactor with no thread
// of its own, and one pacing thread releases each rover's chunks when they fall due. A thread
// per rover (and one more per writer) made the load generator itself the bottleneck: at 600
// rovers it used as much CPU as the server, most of it in the kernel's scheduler.

#include <chrono>
#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "regolith/clients/RegolithClient.h"

namespace regolith::clients {

struct RoverOutcome {
  std::vector<double> latencies_ms;  // chunk completing a window sent -> its estimate received
  std::uint64_t windows = 0;
  std::uint64_t gaps = 0;  // window indices skipped
  absl::Status status;
};

// The telemetry every rover streams: chunks in order, and each chunk's last IMU time [ns].
struct FleetSchedule {
  const std::vector<v1::TelemetryChunk>* chunks = nullptr;
  const std::vector<std::int64_t>* last_ns = nullptr;
  double speed = 1;  // 1 = real time (a chunk leaves once its last sample exists), 0 = at once
  // Rover i starts at start + i * spread / n.
  std::chrono::steady_clock::time_point start;
  std::chrono::microseconds spread{0};
  std::string name_prefix = "rover-";  // rover i is <prefix>i
};

// Streams the schedule from `n` rovers, rover i on channels[i * channels.size() / n] (a few
// rovers per HTTP/2 connection), and waits for every stream to end.
std::vector<RoverOutcome> driveRovers(int n, const std::vector<RegolithClient*>& channels,
                                      const FleetSchedule& schedule);

}  // namespace regolith::clients
