#pragma once
// Online multi-rate alignment: samples of several streams arrive with their own timestamps;
// the aligner emits frames on a common clock (t0 + k / rate_hz), each stream linearly
// interpolated between the two samples that bracket the frame time. A frame is emitted as
// soon as every stream has a sample at or after its time.

#include <deque>
#include <optional>
#include <vector>

#include "absl/status/status.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::telemetry {

class StreamAligner {
 public:
  // `channels_per_stream[i]`: the number of values stream i carries.
  StreamAligner(std::vector<int> channels_per_stream, double rate_hz);

  // Adds one sample. Time must increase strictly per stream (InvalidArgument otherwise).
  absl::Status push(std::size_t stream, Timestamp time_ns, const float* values);

  // Appends every frame that became complete: its time, and its frameChannels() values (the
  // streams' channels concatenated in stream order) to `frame_values`.
  // Time arithmetic is checked: once the next frame time would pass INT64_MAX the clock stops
  // (no frame is ever emitted past it) instead of wrapping round.
  void drain(std::vector<Timestamp>& frame_times, std::vector<float>& frame_values);

  // How many frames drain() would emit once every stream has reached `end_ns`, with the clock
  // starting at `start_ns` if it has not started yet: a bound a caller checks before pushing
  // samples from outside. Exact for a started clock; saturates instead of overflowing.
  std::uint64_t framesUntil(Timestamp start_ns, Timestamp end_ns) const;

  int frameChannels() const { return frame_channels_; }
  double rateHz() const { return rate_hz_; }

 private:
  struct Sample {
    Timestamp time_ns;
    std::vector<float> values;
  };
  std::vector<int> channels_;
  int frame_channels_ = 0;
  double rate_hz_;
  Timestamp period_ns_;
  std::vector<std::deque<Sample>> buffers_;
  std::vector<std::optional<Timestamp>> last_time_;
  std::optional<Timestamp> next_frame_ns_;
  bool clock_ended_ = false;  // the next frame time would overflow int64
};

}  // namespace regolith::telemetry
