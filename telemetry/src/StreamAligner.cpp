#include "regolith/telemetry/StreamAligner.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace regolith::telemetry {
namespace {

// GCC's 128-bit integers, named once (__extension__: not ISO C++, and known not to be).
__extension__ typedef __int128 Int128;

}  // namespace

StreamAligner::StreamAligner(std::vector<int> channels_per_stream, double rate_hz)
    : channels_(std::move(channels_per_stream)),
      rate_hz_(rate_hz),
      period_ns_(static_cast<Timestamp>(std::llround(1e9 / rate_hz))),
      buffers_(channels_.size()),
      last_time_(channels_.size()) {
  for (int c : channels_) frame_channels_ += c;
}

absl::Status StreamAligner::push(std::size_t stream, Timestamp time_ns, const float* values) {
  if (stream >= buffers_.size()) {
    return absl::InvalidArgumentError(absl::StrCat("stream ", stream, " does not exist"));
  }
  if (last_time_[stream] && time_ns <= *last_time_[stream]) {
    return absl::InvalidArgumentError(absl::StrCat(
        "time ", time_ns, " ns is not after the previous sample (", *last_time_[stream], " ns)"));
  }
  last_time_[stream] = time_ns;
  buffers_[stream].push_back({time_ns, std::vector<float>(values, values + channels_[stream])});
  return absl::OkStatus();
}

void StreamAligner::drain(std::vector<Timestamp>& frame_times, std::vector<float>& frame_values) {
  for (const auto& b : buffers_) {
    if (b.empty()) return;
  }
  if (!next_frame_ns_) {
    // The clock starts once every stream has begun: at the latest first sample.
    Timestamp start = buffers_[0].front().time_ns;
    for (const auto& b : buffers_) start = std::max(start, b.front().time_ns);
    next_frame_ns_ = start;
  }
  while (!clock_ended_) {
    const Timestamp t = *next_frame_ns_;
    for (const auto& b : buffers_) {
      if (b.back().time_ns < t) return;  // some stream has not reached t yet
    }
    for (std::size_t s = 0; s < buffers_.size(); ++s) {
      auto& b = buffers_[s];
      // Drop samples that can no longer bracket a frame: keep the last one at or before t.
      while (b.size() >= 2 && b[1].time_ns <= t) b.pop_front();
      const Sample& a = b[0];
      if (a.time_ns >= t || b.size() == 1) {
        frame_values.insert(frame_values.end(), a.values.begin(), a.values.end());
      } else {
        const Sample& c = b[1];
        // Differences in 128 bits: samples may lie more than INT64_MAX ns apart (found by
        // fuzz/aligner), and each difference is still exact before it becomes a double.
        const auto since = static_cast<Int128>(t) - a.time_ns;
        const auto between = static_cast<Int128>(c.time_ns) - a.time_ns;
        const float u =
            static_cast<float>(static_cast<double>(since) / static_cast<double>(between));
        for (int k = 0; k < channels_[s]; ++k)
          frame_values.push_back(a.values[k] + u * (c.values[k] - a.values[k]));
      }
    }
    frame_times.push_back(t);
    Timestamp next = 0;
    if (__builtin_add_overflow(t, period_ns_, &next)) {
      clock_ended_ = true;
    } else {
      next_frame_ns_ = next;
    }
  }
}

std::uint64_t StreamAligner::framesUntil(Timestamp start_ns, Timestamp end_ns) const {
  if (clock_ended_) return 0;
  const Timestamp start = next_frame_ns_ ? *next_frame_ns_ : start_ns;
  if (end_ns < start) return 0;
  const Int128 span = static_cast<Int128>(end_ns) - start;  // cannot overflow in 128 bits
  return static_cast<std::uint64_t>(span / period_ns_) + 1;
}

}  // namespace regolith::telemetry
