#include "regolith/classifier/Windowing.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace regolith::classifier {

std::vector<WindowRef> slidingWindows(const telemetry::Recording& recording,
                                      std::size_t recording_id, const telemetry::WindowSpec& spec,
                                      Eigen::Index begin, Eigen::Index end,
                                      std::size_t* dropped_mixed) {
  std::vector<WindowRef> windows;
  end = std::min(end, recording.sampleCount());
  const Eigen::Index w = spec.span();
  // The windows a StreamWindower cuts from frames begin..end-1 (WindowSpec::completesAt).
  for (Eigen::Index frames = w; begin + frames <= end; frames += spec.step_samples) {
    const Eigen::Index start = begin + frames - w;
    std::int32_t label = telemetry::kUnlabelled;
    bool uniform = !recording.labels.empty();
    if (uniform) {
      label = recording.labels[start];
      uniform = label != telemetry::kUnlabelled &&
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

WindowBatch gatherWindows(const std::vector<telemetry::Recording>& recordings,
                          const std::vector<WindowRef>& windows,
                          const std::vector<Eigen::Index>& channel_rows,
                          const telemetry::WindowSpec& spec) {
  const int window_samples = spec.window_samples;
  WindowBatch batch;
  batch.count = static_cast<int>(windows.size());
  batch.channels = static_cast<int>(channel_rows.size());
  batch.window = window_samples;
  batch.data.resize(static_cast<std::size_t>(batch.count) * batch.channels * batch.window);
  batch.labels.reserve(windows.size());
  batch.units.reserve(windows.size());
  batch.recordings.reserve(windows.size());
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
    batch.units.push_back(ref.unit);
    batch.recordings.push_back(static_cast<std::int32_t>(ref.recording));
  }
  return batch;
}

int distinctUnits(const WindowBatch& batch) {
  if (batch.units.size() != static_cast<std::size_t>(batch.count) ||
      std::find(batch.units.begin(), batch.units.end(), -1) != batch.units.end()) {
    return batch.count;
  }
  std::vector<std::int32_t> units = batch.units;
  std::sort(units.begin(), units.end());
  return static_cast<int>(std::unique(units.begin(), units.end()) - units.begin());
}

WindowBatch selectRows(const WindowBatch& batch, const std::vector<int>& rows) {
  WindowBatch out;
  out.channels = batch.channels, out.window = batch.window;
  out.count = static_cast<int>(rows.size());
  const std::size_t stride = static_cast<std::size_t>(batch.channels) * batch.window;
  out.data.resize(stride * rows.size());
  const bool units = batch.units.size() == batch.labels.size();
  const bool recordings = batch.recordings.size() == batch.labels.size();
  for (std::size_t k = 0; k < rows.size(); ++k) {
    const auto i = static_cast<std::size_t>(rows[k]);
    std::copy(batch.window_data(rows[k]), batch.window_data(rows[k]) + stride,
              out.data.begin() + static_cast<std::ptrdiff_t>(k * stride));
    out.labels.push_back(batch.labels[i]);
    if (units) out.units.push_back(batch.units[i]);
    if (recordings) out.recordings.push_back(batch.recordings[i]);
  }
  return out;
}

WindowBatch concatenate(const WindowBatch& first, const WindowBatch& second) {
  WindowBatch out;
  out.count = first.count + second.count;
  out.channels = first.channels, out.window = first.window;
  out.data.reserve(first.data.size() + second.data.size());
  out.data.insert(out.data.end(), first.data.begin(), first.data.end());
  out.data.insert(out.data.end(), second.data.begin(), second.data.end());
  const auto join = [](std::vector<std::int32_t> a, const std::vector<std::int32_t>& b) {
    a.insert(a.end(), b.begin(), b.end());
    return a;
  };
  out.labels = join(first.labels, second.labels);
  out.units = join(first.units, second.units);
  out.recordings = join(first.recordings, second.recordings);
  return out;
}

}  // namespace regolith::classifier
