#include "regolith/classifier/Normalizer.h"

#include <cmath>

namespace regolith::classifier {

Normalizer::Normalizer(std::vector<float> mean, std::vector<float> stddev)
    : mean_(std::move(mean)), stddev_(std::move(stddev)) {}

Normalizer Normalizer::fit(const WindowBatch& training) {
  std::vector<double> sum(training.channels, 0.0), sum_sq(training.channels, 0.0);
  for (int i = 0; i < training.count; ++i) {
    const float* w = training.window_data(i);
    for (int c = 0; c < training.channels; ++c) {
      for (int t = 0; t < training.window; ++t) {
        const double x = w[c * training.window + t];
        sum[c] += x;
        sum_sq[c] += x * x;
      }
    }
  }
  const double n = static_cast<double>(training.count) * training.window;
  std::vector<float> mean(training.channels, 0.f), stddev(training.channels, 1.f);
  for (int c = 0; c < training.channels && n > 0; ++c) {
    const double m = sum[c] / n;
    const double var = std::max(0.0, sum_sq[c] / n - m * m);
    mean[c] = static_cast<float>(m);
    stddev[c] = var > 1e-12 ? static_cast<float>(std::sqrt(var)) : 1.f;
  }
  return Normalizer(std::move(mean), std::move(stddev));
}

void Normalizer::apply(float* window, int channels, int window_samples) const {
  for (int c = 0; c < channels; ++c) {
    const float m = mean_[c], inv = 1.f / stddev_[c];
    float* row = window + static_cast<std::size_t>(c) * window_samples;
    for (int t = 0; t < window_samples; ++t) row[t] = (row[t] - m) * inv;
  }
}

void Normalizer::apply(WindowBatch& batch) const {
  for (int i = 0; i < batch.count; ++i) apply(batch.window_data(i), batch.channels, batch.window);
}

}  // namespace regolith::classifier
