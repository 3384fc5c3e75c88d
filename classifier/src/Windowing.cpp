#include "regolith/classifier/Windowing.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace regolith::classifier {

absl::StatusOr<WindowSpec> windowsFromSeconds(WindowSpec spec, double window_s, double step_s,
                                              double rate_hz) {
  if (!(rate_hz > 0)) return absl::InvalidArgumentError("the dataset's rate must be > 0");
  if (window_s > 0) {
    const double inputs = std::round(window_s * rate_hz / std::max(1, spec.stride));
    if (!(inputs >= 2) || inputs > 1e6) {
      return absl::InvalidArgumentError(absl::StrCat(
          "--window-s ", window_s, " at ", rate_hz, " Hz (subsample ", spec.stride,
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

std::vector<WindowRef> slidingWindows(const Recording& recording, std::size_t recording_id,
                                      const WindowSpec& spec, Eigen::Index begin, Eigen::Index end,
                                      std::size_t* dropped_mixed) {
  std::vector<WindowRef> windows;
  end = std::min(end, recording.sampleCount());
  const Eigen::Index w = spec.span();
  for (Eigen::Index start = begin; start + w <= end; start += spec.step_samples) {
    std::int32_t label = kUnlabelled;
    bool uniform = !recording.labels.empty();
    if (uniform) {
      label = recording.labels[start];
      uniform = label != kUnlabelled &&
                std::all_of(recording.labels.begin() + start, recording.labels.begin() + start + w,
                            [label](std::int32_t l) { return l == label; });
    }
    if (!uniform) {
      if (dropped_mixed) ++*dropped_mixed;
      continue;
    }
    windows.push_back({recording_id, start, label});
  }
  return windows;
}

WindowBatch gatherWindows(const std::vector<Recording>& recordings,
                          const std::vector<WindowRef>& windows,
                          const std::vector<Eigen::Index>& channel_rows, const WindowSpec& spec) {
  const int window_samples = spec.window_samples;
  WindowBatch batch;
  batch.count = static_cast<int>(windows.size());
  batch.channels = static_cast<int>(channel_rows.size());
  batch.window = window_samples;
  batch.data.resize(static_cast<std::size_t>(batch.count) * batch.channels * batch.window);
  batch.labels.reserve(windows.size());
  for (int i = 0; i < batch.count; ++i) {
    const auto& ref = windows[i];
    const auto& rec = recordings[ref.recording];
    float* out = batch.window_data(i);
    for (int c = 0; c < batch.channels; ++c) {
      const float* src = rec.values.data() + channel_rows[c] * rec.values.cols() + ref.start;
      float* dst = out + static_cast<std::size_t>(c) * window_samples;
      if (spec.stride == 1) {
        std::copy(src, src + window_samples, dst);
      } else {
        for (int t = 0; t < window_samples; ++t)
          dst[t] = src[static_cast<Eigen::Index>(t) * spec.stride];
      }
    }
    batch.labels.push_back(ref.label);
  }
  return batch;
}

}  // namespace regolith::classifier
