#include "regolith/telemetry/Windowing.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace regolith::telemetry {

absl::StatusOr<WindowSpec> windowsFromSeconds(WindowSpec spec, double window_s, double step_s,
                                              double rate_hz) {
  if (!(rate_hz > 0)) return absl::InvalidArgumentError("the dataset's rate must be > 0");
  if (window_s > 0) {
    const double inputs = std::round(window_s * rate_hz / std::max(1, spec.stride));
    if (!(inputs >= 2) || inputs > 1e6) {
      return absl::InvalidArgumentError(
          absl::StrCat("--window-s ", window_s, " at ", rate_hz, " Hz (subsample ", spec.stride,
                       ") gives ", inputs, " network inputs; a window needs 2 to 10^6"));
    }
    spec.window_samples = static_cast<int>(inputs);
  }
  if (step_s > 0) {
    const double samples = std::round(step_s * rate_hz);
    if (!(samples >= 1) || samples > 1e7) {
      return absl::InvalidArgumentError(absl::StrCat("--step-s ", step_s, " at ", rate_hz,
                                                     " Hz is ", samples, " samples; at least 1"));
    }
    spec.step_samples = static_cast<int>(samples);
  }
  return spec;
}

StreamWindower::StreamWindower(WindowSpec spec, int channels, IdleRule idle)
    : spec_(spec),
      channels_(channels),
      idle_(std::move(idle)),
      values_(static_cast<std::size_t>(spec.span()) * channels),
      times_(static_cast<std::size_t>(spec.span())) {}

std::size_t StreamWindower::slot(std::int64_t i) const {
  const std::int64_t span = spec_.span();
  // The oldest frame of a full ring sits where the next frame will be written.
  return static_cast<std::size_t>((frames_ - span + i) % span);
}

bool StreamWindower::push(Timestamp time_ns, const float* frame) {
  const bool still = idle_.standstill([frame](int r) { return frame[r]; });
  if (!still && standstill_run_ >= idle_.min_frames) {
    // An idle run just ended. The dataset loader cut it out of training logs and windowed what
    // follows as a new segment; windows restart here the same way.
    frames_ = 0;
  }
  standstill_run_ = still ? standstill_run_ + 1 : 0;
  const auto at = static_cast<std::size_t>(frames_ % spec_.span());
  std::copy(frame, frame + channels_, values_.begin() + at * channels_);
  times_[at] = time_ns;
  ++frames_;
  return spec_.completesAt(frames_);
}

void StreamWindower::copyWindow(float* out) const {
  const int w = spec_.window_samples;
  for (int t = 0; t < w; ++t) {
    const float* frame =
        values_.data() + slot(static_cast<std::int64_t>(t) * spec_.stride) * channels_;
    for (int c = 0; c < channels_; ++c) out[static_cast<std::size_t>(c) * w + t] = frame[c];
  }
}

Timestamp StreamWindower::windowStartNs() const { return times_[slot(0)]; }
Timestamp StreamWindower::windowEndNs() const { return times_[slot(spec_.span() - 1)]; }

bool StreamWindower::windowIdle() const {
  // The run in progress is idle and reaches into the window (it ends at its last frame). An
  // earlier idle run cannot lie in the window: windows restarted when it ended.
  return !idle_.speed_rows.empty() && standstill_run_ >= idle_.min_frames;
}

std::uint64_t StreamWindower::windowsAfter(std::uint64_t more_frames) const {
  // Windows ending at frame numbers <= x: 0 before the first span, then one per step.
  const auto span = static_cast<std::uint64_t>(spec_.span());
  const auto step = static_cast<std::uint64_t>(spec_.step_samples);
  const auto ended_by = [&](std::uint64_t x) { return x < span ? 0 : (x - span) / step + 1; };
  const auto now = static_cast<std::uint64_t>(frames_);
  // Saturates instead of wrapping: a bound for a caller, never smaller than the truth.
  const std::uint64_t later = more_frames > UINT64_MAX - now ? UINT64_MAX : now + more_frames;
  return ended_by(later) - ended_by(now);
}

void StreamWindower::reset() {
  frames_ = 0;
  standstill_run_ = 0;
}

}  // namespace regolith::telemetry
