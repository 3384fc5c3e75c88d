#pragma once
// Per-channel standardisation (x - mean) / std, fitted on training windows only.

#include <vector>

#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {

class Normalizer {
 public:
  Normalizer() = default;
  Normalizer(std::vector<float> mean, std::vector<float> stddev);

  // Mean and standard deviation of each channel over every sample of every window.
  // A constant channel gets std 1 so it maps to 0 rather than to inf.
  static Normalizer fit(const WindowBatch& training);

  void apply(WindowBatch& batch) const;
  // Normalises one window laid out [channels, window] in place.
  void apply(float* window, int channels, int window_samples) const;

  const std::vector<float>& mean() const { return mean_; }
  const std::vector<float>& stddev() const { return stddev_; }
  int channels() const { return static_cast<int>(mean_.size()); }

 private:
  std::vector<float> mean_;
  std::vector<float> stddev_;
};

}  // namespace regolith::classifier
