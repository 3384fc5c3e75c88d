#pragma once
// Windows over recorded logs (by telemetry::WindowSpec's rule), and the dense window tensors the
// networks consume.

#include <cstdint>
#include <memory>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/telemetry/Recording.h"
#include "regolith/telemetry/Windowing.h"

namespace regolith::classifier {

// A window [start, start + window) of one recording.
struct WindowRef {
  std::size_t recording = 0;
  Eigen::Index start = 0;
  std::int32_t label = telemetry::kUnlabelled;
  std::int32_t unit = -1;  // the split unit it was drawn from (Split.h); -1: none
};

// Windows whose spans lie inside [begin, end) of the recording, stepping from `begin`.
// A window is kept only when every sample carries the same label (mixed or unlabelled windows
// are dropped and counted in `dropped_mixed` when given).
std::vector<WindowRef> slidingWindows(const telemetry::Recording& recording,
                                      std::size_t recording_id, const telemetry::WindowSpec& spec,
                                      Eigen::Index begin, Eigen::Index end,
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
  // Per window its split unit (WindowRef::unit): overlapping windows of one unit are near
  // copies, so a fit on the batch should count units, not windows. Empty: unknown.
  std::vector<std::int32_t> units;
  // Per window the recording it was cut from (WindowRef::recording): windows of one recording
  // share its sensors' biases. Empty: unknown.
  std::vector<std::int32_t> recordings;

  float* window_data(int i) {
    return data.data() + static_cast<std::size_t>(i) * channels * window;
  }
  const float* window_data(int i) const {
    return data.data() + static_cast<std::size_t>(i) * channels * window;
  }
};

// Distinct split units among the batch's windows; its window count when units are unknown.
int distinctUnits(const WindowBatch& batch);

// The windows `rows` of `batch`, in that order, with their labels, units and recordings.
WindowBatch selectRows(const WindowBatch& batch, const std::vector<int>& rows);

// `first`'s windows, then `second`'s (both of one shape).
WindowBatch concatenate(const WindowBatch& first, const WindowBatch& second);

// Copies the windows' samples (every `stride`-th over the span) of the given channel rows.
WindowBatch gatherWindows(const std::vector<telemetry::Recording>& recordings,
                          const std::vector<WindowRef>& windows,
                          const std::vector<Eigen::Index>& channel_rows,
                          const telemetry::WindowSpec& spec);

}  // namespace regolith::classifier
