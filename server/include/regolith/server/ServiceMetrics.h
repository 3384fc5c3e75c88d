#pragma once
// Counters and latency figures of a running server, for GetMetrics and the logs. All methods
// are thread-safe; recording costs a few atomic adds (latencies: one short lock).

#include <array>
#include <atomic>
#include <chrono>
#include <cstdint>
#include <mutex>
#include <vector>

namespace regolith::server {

struct MetricsSnapshot {
  double uptime_s = 0;
  std::uint64_t active_streams = 0, streams_total = 0, streams_failed = 0;
  std::uint64_t windows_total = 0, samples_total = 0, estimates_fused = 0;
  double windows_per_s = 0, samples_per_s = 0;  // over the last kRateWindowS seconds
  // Window cut on the server -> estimate handed to gRPC, over the last kLatencySamples windows.
  double latency_p50_ms = 0, latency_p90_ms = 0, latency_p99_ms = 0, latency_max_ms = 0;
  std::uint64_t batches_total = 0;
  double mean_batch_windows = 0;
  std::uint64_t queue_full_waits = 0;  // windows that waited for room in the inference queue
  std::uint64_t plans_total = 0, exports_total = 0, model_switches = 0;
};

class ServiceMetrics {
 public:
  static constexpr int kRateWindowS = 10;
  static constexpr std::size_t kLatencySamples = 8192;

  ServiceMetrics();

  void streamOpened() { ++active_streams_, ++streams_total_; }
  void streamClosed(bool failed) {
    --active_streams_;
    if (failed) ++streams_failed_;
  }
  void samplesIngested(std::uint64_t n);
  void batchClassified(int windows);
  void windowAnswered(double latency_ms, bool fused);
  void queueFullWait() { ++queue_full_waits_; }
  void planned() { ++plans_; }
  void exported() { ++exports_; }
  void modelSwitched() { ++model_switches_; }

  MetricsSnapshot snapshot() const;  // sorts the latency window: not for hot paths
  std::uint64_t activeStreams() const { return active_streams_; }

 private:
  using Clock = std::chrono::steady_clock;
  // Per-second buckets of the last kRateWindowS seconds, for the current rates.
  struct RateBuckets {
    std::array<std::atomic<std::uint64_t>, kRateWindowS + 2> counts{};
    std::array<std::atomic<std::int64_t>, kRateWindowS + 2> seconds{};
    void add(std::int64_t second, std::uint64_t n);
    double perSecond(std::int64_t now_second, double uptime_s) const;
  };
  std::int64_t secondNow() const;

  Clock::time_point start_;
  std::atomic<std::uint64_t> active_streams_{0}, streams_total_{0}, streams_failed_{0};
  std::atomic<std::uint64_t> windows_{0}, samples_{0}, fused_{0}, batches_{0}, batch_windows_{0};
  std::atomic<std::uint64_t> queue_full_waits_{0}, plans_{0}, exports_{0}, model_switches_{0};
  RateBuckets window_rate_, sample_rate_;
  mutable std::mutex latency_mutex_;
  std::vector<float> latencies_ms_;  // ring buffer
  std::size_t latency_next_ = 0;
};

}  // namespace regolith::server
