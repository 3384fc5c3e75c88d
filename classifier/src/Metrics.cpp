#include "regolith/classifier/Metrics.h"

#include <algorithm>
#include <cmath>
#include <random>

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

double calibratedEceFloor(const std::vector<float>& confidence, int draws, int bins) {
  if (confidence.empty() || draws <= 0) return 0;
  std::mt19937_64 rng(20261218);
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<bool> correct(confidence.size());
  double sum = 0;
  for (int d = 0; d < draws; ++d) {
    for (std::size_t i = 0; i < confidence.size(); ++i) correct[i] = u(rng) < confidence[i];
    sum += topLabelEce(confidence, correct, bins);
  }
  return sum / draws;
}

namespace {

int binOf(float p, int bins) {
  return std::clamp(static_cast<int>(std::ceil(p * bins)) - 1, 0, bins - 1);
}

double meanOf(const std::vector<double>& v) {
  if (v.empty()) return std::nan("");
  double s = 0;
  for (double x : v) s += x;
  return s / static_cast<double>(v.size());
}

}  // namespace

double binaryEce(const std::vector<float>& p, const std::vector<bool>& positive, int bins) {
  std::vector<double> p_sum(bins, 0), pos(bins, 0);
  std::vector<int> n(bins, 0);
  for (std::size_t i = 0; i < p.size(); ++i) {
    const int b = binOf(p[i], bins);
    p_sum[b] += p[i];
    pos[b] += positive[i] ? 1.0 : 0.0;
    ++n[b];
  }
  double ece = 0;
  for (int b = 0; b < bins; ++b) {
    if (n[b])
      ece += (static_cast<double>(n[b]) / p.size()) * std::abs(pos[b] / n[b] - p_sum[b] / n[b]);
  }
  return ece;
}

double auroc(const std::vector<float>& score, const std::vector<bool>& positive) {
  std::vector<std::size_t> order(score.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return score[a] < score[b]; });
  // Mann-Whitney U from average ranks (ties share their rank).
  double rank_sum = 0;
  std::size_t n_pos = 0;
  for (std::size_t i = 0; i < order.size();) {
    std::size_t j = i;
    while (j < order.size() && score[order[j]] == score[order[i]]) ++j;
    const double rank = (static_cast<double>(i + 1) + static_cast<double>(j)) / 2;
    for (std::size_t k = i; k < j; ++k) {
      if (positive[order[k]]) rank_sum += rank, ++n_pos;
    }
    i = j;
  }
  const std::size_t n_neg = score.size() - n_pos;
  if (n_pos == 0 || n_neg == 0) return 0.5;
  return (rank_sum - static_cast<double>(n_pos) * (n_pos + 1) / 2) /
         (static_cast<double>(n_pos) * n_neg);
}

double accuracyAtCoverage(const std::vector<float>& uncertainty, const std::vector<bool>& correct,
                          double coverage) {
  std::vector<std::size_t> order(uncertainty.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::stable_sort(order.begin(), order.end(),
                   [&](std::size_t a, std::size_t b) { return uncertainty[a] < uncertainty[b]; });
  const auto keep =
      static_cast<std::size_t>(std::ceil(coverage * static_cast<double>(order.size())));
  if (keep == 0) return 0;
  std::size_t right = 0;
  for (std::size_t i = 0; i < keep; ++i) right += correct[order[i]];
  return static_cast<double>(right) / static_cast<double>(keep);
}

std::vector<WindowOutcome> windowOutcomes(const Prediction& prediction,
                                          const std::vector<std::int32_t>& labels) {
  std::vector<WindowOutcome> out(static_cast<std::size_t>(prediction.windows()));
  for (int i = 0; i < prediction.windows(); ++i) {
    const int p = prediction.predictedClass(i), y = labels[static_cast<std::size_t>(i)];
    out[static_cast<std::size_t>(i)] = {
        prediction.mean_probabilities(i, p), prediction.mean_probabilities(i, y),
        prediction.predictive_entropy[i], prediction.mutual_information[i], p == y};
  }
  return out;
}

PooledMetrics pooledMetrics(const std::vector<WindowOutcome>& outcomes) {
  PooledMetrics m;
  m.windows = static_cast<int>(outcomes.size());
  if (outcomes.empty()) return m;
  std::vector<float> confidence, entropy, mutual_information;
  std::vector<bool> correct, wrong;
  for (const auto& o : outcomes) {
    confidence.push_back(o.confidence);
    entropy.push_back(o.predictive_entropy);
    mutual_information.push_back(o.mutual_information);
    correct.push_back(o.correct);
    wrong.push_back(!o.correct);
    m.accuracy += o.correct ? 1 : 0;
    m.nll -= std::log(std::max(1e-12, static_cast<double>(o.true_probability)));
  }
  m.accuracy /= m.windows;
  m.nll /= m.windows;
  m.ece_top_label = topLabelEce(confidence, correct);
  m.ece_top_label_floor = calibratedEceFloor(confidence);
  // auroc()'s 0.5 for an empty side would read as "ranks errors no better than chance".
  if (m.accuracy > 0 && m.accuracy < 1) {
    m.auroc_error_entropy = auroc(entropy, wrong);
    m.auroc_error_mutual_information = auroc(mutual_information, wrong);
  }
  return m;
}

ClassificationMetrics computeMetrics(const Prediction& prediction,
                                     const std::vector<std::int32_t>& labels, int classes) {
  ClassificationMetrics m;
  m.windows = prediction.windows();
  m.confusion.assign(classes, std::vector<int>(classes, 0));
  for (int i = 0; i < m.windows; ++i) {
    ++m.confusion[labels[i]][prediction.predictedClass(i)];
    m.entropy_mean += prediction.predictive_entropy[i];
    m.mutual_info_mean += prediction.mutual_information[i];
  }
  if (m.windows == 0) return m;
  m.entropy_mean /= m.windows;
  m.mutual_info_mean /= m.windows;
  // The figures that need no class list, as pooled over folds: one definition for both.
  const PooledMetrics pooled = pooledMetrics(windowOutcomes(prediction, labels));
  m.accuracy = pooled.accuracy;
  m.ece_top_label = pooled.ece_top_label;
  m.ece_top_label_floor = pooled.ece_top_label_floor;
  m.nll = pooled.nll;
  m.auroc_error_entropy = pooled.auroc_error_entropy;
  m.auroc_error_mutual_information = pooled.auroc_error_mutual_information;
  std::vector<float> entropy(static_cast<std::size_t>(m.windows));
  std::vector<bool> correct(static_cast<std::size_t>(m.windows));
  std::vector<double> h_right, h_wrong, h_tp, h_tn, h_fp, h_fn;
  for (int i = 0; i < m.windows; ++i) {
    const int y = labels[i], p = prediction.predictedClass(i);
    const float h = prediction.predictive_entropy[i];
    entropy[i] = h;
    correct[i] = p == y;
    (p == y ? h_right : h_wrong).push_back(h);
    for (int k = 0; k < classes; ++k) {
      const double d = prediction.mean_probabilities(i, k) - (k == y ? 1.0 : 0.0);
      m.brier += d * d;
    }
    if (classes == 2) (p == 1 ? (y == 1 ? h_tp : h_fp) : (y == 0 ? h_tn : h_fn)).push_back(h);
  }
  m.brier /= m.windows;
  m.entropy_correct_mean = meanOf(h_right);
  m.entropy_incorrect_mean = meanOf(h_wrong);
  m.accuracy_at_90_coverage = accuracyAtCoverage(entropy, correct, 0.9);
  m.accuracy_at_80_coverage = accuracyAtCoverage(entropy, correct, 0.8);
  if (classes == 2) {
    m.entropy_tp = meanOf(h_tp), m.entropy_tn = meanOf(h_tn), m.entropy_fp = meanOf(h_fp),
    m.entropy_fn = meanOf(h_fn);
    std::vector<float> p1(static_cast<std::size_t>(m.windows));
    std::vector<bool> is1(static_cast<std::size_t>(m.windows));
    for (int i = 0; i < m.windows; ++i)
      p1[i] = prediction.mean_probabilities(i, 1), is1[i] = labels[i] == 1;
    m.ece_binary = binaryEce(p1, is1);
  }
  m.f1_per_class.assign(classes, 0.0);
  m.precision_per_class.assign(classes, 0.0);
  m.recall_per_class.assign(classes, 0.0);
  for (int k = 0; k < classes; ++k) {
    int tp = m.confusion[k][k], fp = 0, fn = 0, support = 0;
    for (int j = 0; j < classes; ++j) {
      support += m.confusion[k][j];
      if (j != k) fp += m.confusion[j][k], fn += m.confusion[k][j];
    }
    m.precision_per_class[k] = tp + fp > 0 ? static_cast<double>(tp) / (tp + fp) : 0.0;
    m.recall_per_class[k] = tp + fn > 0 ? static_cast<double>(tp) / (tp + fn) : 0.0;
    const double denom = 2.0 * tp + fp + fn;
    m.f1_per_class[k] = denom > 0 ? 2.0 * tp / denom : 0.0;
    m.f1_weighted += m.f1_per_class[k] * support / m.windows;
  }
  m.selected = m.entropy_mean <= 0.1 && std::all_of(m.f1_per_class.begin(), m.f1_per_class.end(),
                                                    [](double f) { return f >= 0.9; });
  return m;
}

}  // namespace regolith::classifier
