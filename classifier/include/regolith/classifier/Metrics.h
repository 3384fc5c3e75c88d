#pragma once
// Classification and calibration metrics of a Prediction against true labels.

#include <string>
#include <vector>

#include "regolith/classifier/Uncertainty.h"

namespace regolith::classifier {

struct ClassificationMetrics {
  int windows = 0;
  double accuracy = 0;
  std::vector<double> f1_per_class;
  double f1_weighted = 0;
  double ece_top_label = 0;  // 15 equal-width bins of the top-label confidence
  double entropy_mean = 0;
  double mutual_info_mean = 0;
  std::vector<std::vector<int>> confusion;  // [true][predicted]
};

ClassificationMetrics computeMetrics(const Prediction& prediction,
                                     const std::vector<std::int32_t>& labels, int classes);

// Top-label expected calibration error: sum over bins of (n_b / n) |acc_b - conf_b|.
double topLabelEce(const std::vector<float>& confidence, const std::vector<bool>& correct,
                   int bins = 15);

}  // namespace regolith::classifier
