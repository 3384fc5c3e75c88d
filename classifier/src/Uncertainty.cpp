#include "regolith/classifier/Uncertainty.h"

#include <algorithm>
#include <cmath>

namespace regolith::classifier {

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
