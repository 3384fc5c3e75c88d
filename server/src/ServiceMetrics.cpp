#include "regolith/server/ServiceMetrics.h"

#include <algorithm>
#include <cmath>

namespace regolith::server {

ServiceMetrics::ServiceMetrics() : start_(Clock::now()) { latencies_ms_.reserve(kLatencySamples); }

std::int64_t ServiceMetrics::secondNow() const {
  return std::chrono::duration_cast<std::chrono::seconds>(Clock::now() - start_).count();
}

void ServiceMetrics::RateBuckets::add(std::int64_t second, std::uint64_t n) {
  const std::size_t slot = static_cast<std::size_t>(second) % counts.size();
  // The first writer of a new second resets its slot; a racing add may be counted in the
  // previous second's total, which is noise well below a rate's precision.
  if (seconds[slot].exchange(second) != second) counts[slot] = 0;
  counts[slot] += n;
}

double ServiceMetrics::RateBuckets::perSecond(std::int64_t now, double uptime_s) const {
  // Complete seconds only: [now - kRateWindowS, now).
  std::uint64_t total = 0;
  for (std::size_t i = 0; i < counts.size(); ++i) {
    const auto s = seconds[i].load();
    if (s < now && s >= now - kRateWindowS) total += counts[i].load();
  }
  const double span = std::min<double>(kRateWindowS, std::max(1.0, std::floor(uptime_s)));
  return static_cast<double>(total) / span;
}

void ServiceMetrics::samplesIngested(std::uint64_t n) {
  samples_ += n;
  sample_rate_.add(secondNow(), n);
}

void ServiceMetrics::batchClassified(int windows) {
  ++batches_;
  batch_windows_ += static_cast<std::uint64_t>(windows);
}

void ServiceMetrics::windowAnswered(double latency_ms, bool fused) {
  ++windows_;
  if (fused) ++fused_;
  window_rate_.add(secondNow(), 1);
  std::lock_guard lock(latency_mutex_);
  if (latencies_ms_.size() < kLatencySamples) {
    latencies_ms_.push_back(static_cast<float>(latency_ms));
  } else {
    latencies_ms_[latency_next_] = static_cast<float>(latency_ms);
    latency_next_ = (latency_next_ + 1) % kLatencySamples;
  }
}

MetricsSnapshot ServiceMetrics::snapshot() const {
  MetricsSnapshot m;
  m.uptime_s = std::chrono::duration<double>(Clock::now() - start_).count();
  m.active_streams = active_streams_;
  m.streams_total = streams_total_;
  m.streams_failed = streams_failed_;
  m.windows_total = windows_;
  m.samples_total = samples_;
  m.estimates_fused = fused_;
  const auto now = secondNow();
  m.windows_per_s = window_rate_.perSecond(now, m.uptime_s);
  m.samples_per_s = sample_rate_.perSecond(now, m.uptime_s);
  m.batches_total = batches_;
  m.mean_batch_windows =
      m.batches_total ? static_cast<double>(batch_windows_) / static_cast<double>(batches_) : 0;
  m.queue_full_waits = queue_full_waits_;
  m.plans_total = plans_;
  m.exports_total = exports_;
  m.model_switches = model_switches_;
  std::vector<float> sorted;
  {
    std::lock_guard lock(latency_mutex_);
    sorted = latencies_ms_;
  }
  if (!sorted.empty()) {
    std::sort(sorted.begin(), sorted.end());
    const auto at = [&](double q) {
      return sorted[std::min(sorted.size() - 1, static_cast<std::size_t>(q * sorted.size()))];
    };
    m.latency_p50_ms = at(0.50);
    m.latency_p90_ms = at(0.90);
    m.latency_p99_ms = at(0.99);
    m.latency_max_ms = sorted.back();
  }
  return m;
}

}  // namespace regolith::server
