#pragma once
// Summary statistics of M stochastic forward passes: mean probabilities, predictive entropy
// H(mean p), expected entropy mean H(p) and mutual information H(mean p) - mean H(p) [nats].

#include <Eigen/Core>
#include <vector>

namespace regolith::classifier {

// Rows are windows, columns classes.
using ProbabilityMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
// Rows are windows, columns the network's features before its head.
using FeatureMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;

struct Prediction {
  ProbabilityMatrix mean_probabilities;  // [windows, classes]
  Eigen::VectorXf predictive_entropy;    // [windows]
  Eigen::VectorXf expected_entropy;      // [windows]
  Eigen::VectorXf mutual_information;    // [windows]
  Eigen::VectorXf pass_spread;           // [windows] mean over classes of the std over passes
  Eigen::VectorXf novelty_score;         // [windows] > 1: novel terrain (Novelty.h); empty: none
  Eigen::VectorXf terrain_density_nll;   // [windows] TerrainDensity::score; empty: none
  Eigen::VectorXf feature_density_nll;   // [windows] FeatureDensity::score; empty: none
  Eigen::VectorXf waveform_residual;     // [windows] WaveformModel::score; empty: none
  int mc_samples = 1;

  int windows() const { return static_cast<int>(mean_probabilities.rows()); }
  int predictedClass(int window) const;
};

// Entropy of a probability vector [nats]; 0 log 0 = 0.
float entropy(const float* p, int classes);

// The given windows' rows of a prediction, in that order.
Prediction selectWindows(const Prediction& prediction, const std::vector<int>& windows);

// The rows of `first`, then those of `second` (same classes and MC passes); a per-window figure
// that either lacks is left empty.
Prediction concatenate(const Prediction& first, const Prediction& second);

// Builds a Prediction from per-pass probabilities laid out [passes, windows, classes].
Prediction summarisePasses(const float* pass_probabilities, int passes, int windows, int classes);

}  // namespace regolith::classifier
