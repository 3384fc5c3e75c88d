#pragma once
// Classification and calibration metrics of a Prediction against true labels.

#include <cmath>
#include <string>
#include <vector>

#include "regolith/classifier/Uncertainty.h"

namespace regolith::classifier {

struct ClassificationMetrics {
  int windows = 0;
  double accuracy = 0;
  std::vector<double> precision_per_class, recall_per_class, f1_per_class;
  double f1_weighted = 0;
  double ece_top_label = 0;  // 15 equal-width bins of the top-label confidence
  // The top-label ECE that a perfectly calibrated model with these confidences would show on
  // this many windows (calibratedEceFloor): an ECE near it is sampling noise, not miscalibration.
  double ece_top_label_floor = 0;
  double ece_binary = -1;  // K = 2 only (else -1): the paper's form over p(class 1), 15 bins
  double brier = 0;        // mean over windows of sum_k (p_k - y_k)^2
  double nll = 0;          // mean -log p(true class), p clamped at 1e-12
  double entropy_mean = 0;
  double mutual_info_mean = 0;
  double entropy_correct_mean = 0, entropy_incorrect_mean = 0;
  // K = 2, class 1 positive: mean entropy of true/false positives/negatives (NaN when empty).
  double entropy_tp = 0, entropy_tn = 0, entropy_fp = 0, entropy_fn = 0;
  // How well entropy ranks errors above correct windows; NaN (JSON null) when the windows hold
  // no error or no correct one, as nothing is there to rank.
  double auroc_error_entropy = std::nan("");
  double auroc_error_mutual_information = std::nan("");  // the same for the epistemic part alone
  double accuracy_at_90_coverage = 0;                    // keeping the 90 % least uncertain windows
  double accuracy_at_80_coverage = 0;
  bool selected = false;  // paper's rule: every class F1 >= 0.9 and mean entropy <= 0.1
  std::vector<std::vector<int>> confusion;  // [true][predicted]
};

ClassificationMetrics computeMetrics(const Prediction& prediction,
                                     const std::vector<std::int32_t>& labels, int classes);

// One test window's outcome, kept so that figures can be computed over windows that different
// models predicted (cross-validation's out-of-fold figures: each fold's test part under its own
// model, all folds together).
struct WindowOutcome {
  float confidence = 0;          // the predicted class's mean probability
  float true_probability = 0;    // the true class's mean probability
  float predictive_entropy = 0;  // [nats]
  float mutual_information = 0;  // [nats]
  bool correct = false;
};
std::vector<WindowOutcome> windowOutcomes(const Prediction& prediction,
                                          const std::vector<std::int32_t>& labels);

// The figures that need no class list, over pooled outcomes. ECE's upward bias shrinks with the
// window count, so over all folds' windows it measures calibration with a lower floor than any
// one fold's test part can (ece_top_label_floor says how low).
struct PooledMetrics {
  int windows = 0;
  double accuracy = 0;
  double ece_top_label = 0, ece_top_label_floor = 0;  // 15 bins, as ClassificationMetrics
  double nll = 0;                                     // mean -log p(true class), p >= 1e-12
  // NaN when the outcomes hold no error or no correct window, as ClassificationMetrics.
  double auroc_error_entropy = std::nan(""), auroc_error_mutual_information = std::nan("");
};
PooledMetrics pooledMetrics(const std::vector<WindowOutcome>& outcomes);

// Binary ECE (the paper's): bins over the predicted probability of the positive class,
// sum over bins of (n_b / n) |fraction positive_b - mean predicted_b|.
double binaryEce(const std::vector<float>& positive_probability, const std::vector<bool>& positive,
                 int bins = 15);
// Area under the ROC curve of `score` for telling `positive` items from the rest (ties count
// half). 0.5 when either side is empty.
double auroc(const std::vector<float>& score, const std::vector<bool>& positive);
// Accuracy on the `coverage` fraction of windows with the lowest `uncertainty`.
double accuracyAtCoverage(const std::vector<float>& uncertainty, const std::vector<bool>& correct,
                          double coverage);

// Top-label expected calibration error: sum over bins of (n_b / n) |acc_b - conf_b|.
double topLabelEce(const std::vector<float>& confidence, const std::vector<bool>& correct,
                   int bins = 15);
// The mean top-label ECE over `draws` outcomes drawn as if each window were right with exactly
// its confidence, independently (a fixed seed, so the figure is reproducible). ECE is biased
// upwards on a finite sample: a calibrated model's few errors land unevenly over the bins. Test
// windows that overlap in time are not independent, so the true floor is higher still.
double calibratedEceFloor(const std::vector<float>& confidence, int draws = 200, int bins = 15);

}  // namespace regolith::classifier
