#pragma once
// Windows over a stream of frames on one clock: the one rule for where windows start and what
// they hold, shared by training and evaluation (over whole recordings) and by the server (over
// live telemetry, through StreamWindower).

#include <cmath>
#include <cstdint>
#include <optional>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::telemetry {

// A window of `window_samples` network inputs taken every `stride` frames (stride 1: a plain
// sliding window; stride f: the paper's subsampling, every f-th frame), so one window spans
// (window_samples - 1) * stride + 1 frames. Windows start every `step_samples` frames.
struct WindowSpec {
  int window_samples = 400;
  int step_samples = 100;
  int stride = 1;

  std::int64_t span() const { return static_cast<std::int64_t>(window_samples - 1) * stride + 1; }
  // Whether the window ending with the `frames`-th frame of a stretch (counted from 1) is one
  // of the windows: the first ends once `span()` frames are in, then one every step.
  bool completesAt(std::int64_t frames) const {
    return frames >= span() && (frames - span()) % step_samples == 0;
  }
  bool operator==(const WindowSpec& o) const {
    return window_samples == o.window_samples && step_samples == o.step_samples &&
           stride == o.stride;
  }
  bool operator!=(const WindowSpec& o) const { return !(*this == o); }
};

// Window length and step in seconds at a clock of `rate_hz`, so one command line fits robots
// of any rate: window_samples = round(window_s * rate / stride) network inputs (the span then
// covers window_s), step_samples = round(step_s * rate). A value <= 0 keeps `spec`'s.
// InvalidArgument naming --window-s / --step-s when a window would hold fewer than 2 inputs or
// the step less than one sample.
absl::StatusOr<WindowSpec> windowsFromSeconds(WindowSpec spec, double window_s, double step_s,
                                              double rate_hz);

// When the rover stands still: the mean |speed| over `speed_rows` (positions in the frame)
// under `threshold` (the channels' units) is a standstill frame. A run of at least
// `min_frames` standstill frames is idle: the dataset loader cuts such runs out of training
// logs (so no training window holds any of one) and the server flags a window that reaches
// into one instead of classifying it.
struct IdleRule {
  std::vector<int> speed_rows;  // empty: nothing is ever idle
  double threshold = 0.05;
  std::int64_t min_frames = 1;

  // A run of `seconds` at `rate_hz` in frames, rounded up.
  static std::int64_t framesFor(double seconds, double rate_hz) {
    return static_cast<std::int64_t>(std::ceil(seconds * rate_hz));
  }
  bool operator==(const IdleRule& o) const {
    return speed_rows == o.speed_rows && threshold == o.threshold && min_frames == o.min_frames;
  }

  // `speed_at(row)` reads a frame's value at a frame position.
  template <typename ValueAt>
  bool standstill(ValueAt speed_at) const {
    if (speed_rows.empty()) return false;
    double sum = 0;
    for (int r : speed_rows) sum += std::abs(static_cast<double>(speed_at(r)));
    return sum / static_cast<double>(speed_rows.size()) < threshold;
  }
};

// Cuts windows from frames pushed one at a time, keeping only the last span() frames in a ring
// buffer (no allocation per frame). Window boundaries follow WindowSpec::completesAt counted
// from the first frame after construction, reset(), or the end of an idle run: the dataset
// loader cuts idle runs out and windows each moving segment from its start, and the stream
// does the same, so a log streamed through the server is cut into the windows training saw,
// plus the windows the loader could not have (those flagged idle, and those whose span ends
// inside the first min_frames of an idle run, which no causal rule can know yet).
class StreamWindower {
 public:
  StreamWindower(WindowSpec spec, int channels, IdleRule idle = {});

  // Adds one frame of `channels()` values at `time_ns`; true when a window ends with it.
  bool push(Timestamp time_ns, const float* frame);
  // The window that ended with the last push: [channels, window_samples], channel-major,
  // every stride-th frame of the span.
  void copyWindow(float* out) const;
  Timestamp windowStartNs() const;
  Timestamp windowEndNs() const;
  // Whether that window reaches into an idle run: standstill for at least min_frames up to its
  // last frame (IdleRule). The loader cuts such runs out of training logs whole, so training
  // has no window like it.
  bool windowIdle() const;
  // How many windows `more_frames` further pushes would complete, for a caller's bound before
  // accepting input from outside (exact unless an idle run ends among them, which only delays
  // the windows after it by a span).
  std::uint64_t windowsAfter(std::uint64_t more_frames) const;
  // Forgets every frame: the next window needs a full span again.
  void reset();

  const WindowSpec& spec() const { return spec_; }
  int channels() const { return channels_; }

 private:
  // Ring position of the i-th frame of the current span (0 = oldest).
  std::size_t slot(std::int64_t i) const;

  WindowSpec spec_;
  int channels_;
  IdleRule idle_;
  std::vector<float> values_;        // span() frames x channels, ring
  std::vector<Timestamp> times_;     // span(), ring
  std::int64_t frames_ = 0;          // pushed since construction / reset
  std::int64_t standstill_run_ = 0;  // standstill frames up to the newest
};

}  // namespace regolith::telemetry
