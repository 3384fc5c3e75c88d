#include "regolith/classifier/Uncertainty.h"

#include <algorithm>
#include <cmath>
#include <limits>
#include <vector>

namespace regolith::classifier {

Prediction selectWindows(const Prediction& p, const std::vector<int>& windows) {
  Prediction out;
  const auto n = static_cast<Eigen::Index>(windows.size());
  out.mc_samples = p.mc_samples;
  out.mean_probabilities.resize(n, p.mean_probabilities.cols());
  out.predictive_entropy.resize(n);
  out.expected_entropy.resize(n);
  out.mutual_information.resize(n);
  out.pass_spread.resize(p.pass_spread.size() > 0 ? n : 0);
  out.novelty_score.resize(p.novelty_score.size() > 0 ? n : 0);
  out.terrain_density_nll.resize(p.terrain_density_nll.size() > 0 ? n : 0);
  out.feature_density_nll.resize(p.feature_density_nll.size() > 0 ? n : 0);
  out.waveform_residual.resize(p.waveform_residual.size() > 0 ? n : 0);
  for (Eigen::Index i = 0; i < n; ++i) {
    const int w = windows[static_cast<std::size_t>(i)];
    out.mean_probabilities.row(i) = p.mean_probabilities.row(w);
    out.predictive_entropy[i] = p.predictive_entropy[w];
    out.expected_entropy[i] = p.expected_entropy[w];
    out.mutual_information[i] = p.mutual_information[w];
    if (out.pass_spread.size() > 0) out.pass_spread[i] = p.pass_spread[w];
    if (out.novelty_score.size() > 0) out.novelty_score[i] = p.novelty_score[w];
    if (out.terrain_density_nll.size() > 0) out.terrain_density_nll[i] = p.terrain_density_nll[w];
    if (out.feature_density_nll.size() > 0) out.feature_density_nll[i] = p.feature_density_nll[w];
    if (out.waveform_residual.size() > 0) out.waveform_residual[i] = p.waveform_residual[w];
  }
  return out;
}

Prediction concatenate(const Prediction& first, const Prediction& second) {
  Prediction out;
  out.mc_samples = first.mc_samples;
  out.mean_probabilities.resize(first.windows() + second.windows(),
                                first.mean_probabilities.cols());
  out.mean_probabilities << first.mean_probabilities, second.mean_probabilities;
  const auto join = [&](Eigen::VectorXf Prediction::*figure) {
    const Eigen::VectorXf &a = first.*figure, &b = second.*figure;
    Eigen::VectorXf& joined = out.*figure;
    if (a.size() != first.windows() || b.size() != second.windows()) return;
    joined.resize(a.size() + b.size());
    joined << a, b;
  };
  for (auto figure : {&Prediction::predictive_entropy, &Prediction::expected_entropy,
                      &Prediction::mutual_information, &Prediction::pass_spread,
                      &Prediction::novelty_score, &Prediction::terrain_density_nll,
                      &Prediction::feature_density_nll, &Prediction::waveform_residual})
    join(figure);
  return out;
}

float entropy(const float* p, int classes) {
  double h = 0;
  for (int k = 0; k < classes; ++k) {
    if (p[k] > 0) h -= static_cast<double>(p[k]) * std::log(static_cast<double>(p[k]));
  }
  return static_cast<float>(h);
}

int Prediction::predictedClass(int window) const {
  Eigen::Index best = 0;
  mean_probabilities.row(window).maxCoeff(&best);
  return static_cast<int>(best);
}

Prediction summarisePasses(const float* pass_probabilities, int passes, int windows, int classes) {
  Prediction out;
  out.mc_samples = passes;
  out.mean_probabilities = ProbabilityMatrix::Zero(windows, classes);
  out.predictive_entropy.resize(windows);
  out.expected_entropy = Eigen::VectorXf::Zero(windows);
  out.mutual_information.resize(windows);
  out.pass_spread = Eigen::VectorXf::Zero(windows);
  const auto at = [&](int m, int i) {
    return pass_probabilities + (static_cast<std::size_t>(m) * windows + i) * classes;
  };
  for (int i = 0; i < windows; ++i) {
    for (int m = 0; m < passes; ++m) {
      const float* p = at(m, i);
      for (int k = 0; k < classes; ++k) out.mean_probabilities(i, k) += p[k];
      out.expected_entropy[i] += entropy(p, classes);
    }
    out.mean_probabilities.row(i) /= static_cast<float>(passes);
    out.expected_entropy[i] /= static_cast<float>(passes);
    out.predictive_entropy[i] = entropy(out.mean_probabilities.row(i).data(), classes);
    // Jensen: H(mean) >= mean H, up to rounding.
    out.mutual_information[i] = std::max(0.f, out.predictive_entropy[i] - out.expected_entropy[i]);
    double spread = 0;
    for (int k = 0; k < classes; ++k) {
      double var = 0;
      for (int m = 0; m < passes; ++m) {
        const double d = at(m, i)[k] - out.mean_probabilities(i, k);
        var += d * d;
      }
      spread += std::sqrt(var / passes);
    }
    out.pass_spread[i] = static_cast<float>(spread / classes);
  }
  return out;
}

}  // namespace regolith::classifier
