#pragma once
// Sliding windows over recordings, and the dense window tensors the networks consume.

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Recording.h"

namespace regolith::classifier {

// A window of `window_samples` network inputs taken every `stride` samples (stride 1: a plain
// sliding window; stride f: the paper's subsampling, every f-th sample), so one window spans
// (window_samples - 1) * stride + 1 samples of the log. Windows start every `step_samples`.
struct WindowSpec {
  int window_samples = 400;
  int step_samples = 100;
  int stride = 1;

  Eigen::Index span() const { return static_cast<Eigen::Index>(window_samples - 1) * stride + 1; }
};

// Window length and step in seconds at a dataset's clock `rate_hz`, so one command line fits
// robots of any rate: window_samples = round(window_s * rate / stride) network inputs (the span
// then covers window_s), step_samples = round(step_s * rate). A value <= 0 keeps `spec`'s.
// InvalidArgument naming --window-s / --step-s when a window would hold fewer than 2 inputs or
// the step less than one sample.
absl::StatusOr<WindowSpec> windowsFromSeconds(WindowSpec spec, double window_s, double step_s,
                                              double rate_hz);

// A window [start, start + window) of one recording.
struct WindowRef {
  std::size_t recording = 0;
  Eigen::Index start = 0;
  std::int32_t label = kUnlabelled;
};

// Windows whose spans lie inside [begin, end) of the recording, stepping from `begin`.
// A window is kept only when every sample carries the same label (mixed or unlabelled windows
// are dropped and counted in `dropped_mixed` when given).
std::vector<WindowRef> slidingWindows(const Recording& recording, std::size_t recording_id,
                                      const WindowSpec& spec, Eigen::Index begin, Eigen::Index end,
                                      std::size_t* dropped_mixed = nullptr);

// Leaves floats uninitialised on resize: window batches are filled right after, and zeroing
// hundreds of megabytes first costs as much as the copy itself.
// (A standalone allocator: one derived from std::allocator would still take libstdc++'s
// memset path for std::allocator.)
template <typename T>
struct DefaultInitAllocator {
  using value_type = T;
  DefaultInitAllocator() = default;
  template <typename U>
  DefaultInitAllocator(const DefaultInitAllocator<U>&) noexcept {}
  T* allocate(std::size_t n) { return std::allocator<T>{}.allocate(n); }
  void deallocate(T* p, std::size_t n) noexcept { std::allocator<T>{}.deallocate(p, n); }
  template <typename U>
  void construct(U* p) noexcept {
    ::new (static_cast<void*>(p)) U;
  }
  template <typename U, typename... Args>
  void construct(U* p, Args&&... args) {
    ::new (static_cast<void*>(p)) U(std::forward<Args>(args)...);
  }
  template <typename U>
  bool operator==(const DefaultInitAllocator<U>&) const noexcept {
    return true;
  }
  template <typename U>
  bool operator!=(const DefaultInitAllocator<U>&) const noexcept {
    return false;
  }
};
using FloatBuffer = std::vector<float, DefaultInitAllocator<float>>;

// Dense windows [count, channels, window] in row-major order, ready for a network.
struct WindowBatch {
  int count = 0;
  int channels = 0;
  int window = 0;
  FloatBuffer data;                  // count * channels * window
  std::vector<std::int32_t> labels;  // count

  float* window_data(int i) {
    return data.data() + static_cast<std::size_t>(i) * channels * window;
  }
  const float* window_data(int i) const {
    return data.data() + static_cast<std::size_t>(i) * channels * window;
  }
};

// Copies the windows' samples (every `stride`-th over the span) of the given channel rows.
WindowBatch gatherWindows(const std::vector<Recording>& recordings,
                          const std::vector<WindowRef>& windows,
                          const std::vector<Eigen::Index>& channel_rows, const WindowSpec& spec);

}  // namespace regolith::classifier
