#include "regolith/classifier/Metrics.h"

#include <algorithm>
#include <cmath>

namespace regolith::classifier {

double topLabelEce(const std::vector<float>& confidence, const std::vector<bool>& correct,
                   int bins) {
  std::vector<double> conf_sum(bins, 0), acc_sum(bins, 0);
  std::vector<int> count(bins, 0);
  for (std::size_t i = 0; i < confidence.size(); ++i) {
    // Bin b holds (b/bins, (b+1)/bins]; confidence 0 falls into the first bin.
    int b = static_cast<int>(std::ceil(confidence[i] * bins)) - 1;
    b = std::clamp(b, 0, bins - 1);
    conf_sum[b] += confidence[i];
    acc_sum[b] += correct[i] ? 1.0 : 0.0;
    ++count[b];
  }
  double ece = 0;
  const double n = static_cast<double>(confidence.size());
  for (int b = 0; b < bins; ++b) {
    if (count[b] == 0) continue;
    ece += (count[b] / n) * std::abs(acc_sum[b] / count[b] - conf_sum[b] / count[b]);
  }
  return ece;
}

ClassificationMetrics computeMetrics(const Prediction& prediction,
                                     const std::vector<std::int32_t>& labels, int classes) {
  ClassificationMetrics m;
  m.windows = prediction.windows();
  m.confusion.assign(classes, std::vector<int>(classes, 0));
  std::vector<float> confidence;
  std::vector<bool> correct;
  int right = 0;
  for (int i = 0; i < m.windows; ++i) {
    const int p = prediction.predictedClass(i);
    const int y = labels[i];
    ++m.confusion[y][p];
    right += p == y;
    confidence.push_back(prediction.mean_probabilities(i, p));
    correct.push_back(p == y);
    m.entropy_mean += prediction.predictive_entropy[i];
    m.mutual_info_mean += prediction.mutual_information[i];
  }
  if (m.windows == 0) return m;
  m.accuracy = static_cast<double>(right) / m.windows;
  m.entropy_mean /= m.windows;
  m.mutual_info_mean /= m.windows;
  m.ece_top_label = topLabelEce(confidence, correct);
  m.f1_per_class.assign(classes, 0.0);
  for (int k = 0; k < classes; ++k) {
    int tp = m.confusion[k][k], fp = 0, fn = 0, support = 0;
    for (int j = 0; j < classes; ++j) {
      support += m.confusion[k][j];
      if (j != k) fp += m.confusion[j][k], fn += m.confusion[k][j];
    }
    const double denom = 2.0 * tp + fp + fn;
    m.f1_per_class[k] = denom > 0 ? 2.0 * tp / denom : 0.0;
    m.f1_weighted += m.f1_per_class[k] * support / m.windows;
  }
  return m;
}

}  // namespace regolith::classifier
