// Scoring novelty: ranks against validation windows and the combined threshold (the
// densities themselves are in Densities.cpp).
#include "regolith/classifier/Novelty.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace regolith::classifier {
namespace {

// A share of validation windows to flag: fit() and setFalseAlarm() take the same ones.
absl::Status checkFalseAlarm(double share) {
  if (share > 0 && share < 1) return absl::OkStatus();
  return absl::InvalidArgumentError(
      absl::StrCat("the novelty false-alarm share must lie in (0, 1), got ", share));
}

// The index q such that a share (1 - false_alarm) of `values` is at most values[q], as the
// novelty threshold has always been chosen.
double upperQuantile(std::vector<double> values, double false_alarm) {
  const std::size_t n = values.size();
  const auto keep = static_cast<std::size_t>(
      std::ceil((1.0 - std::clamp(false_alarm, 0.0, 1.0)) * static_cast<double>(n)));
  const std::size_t k = std::min<std::size_t>(n - 1, keep == 0 ? 0 : keep - 1);
  std::nth_element(values.begin(), values.begin() + static_cast<std::ptrdiff_t>(k), values.end());
  return values[k];
}
}  // namespace

ScoreQuantiles::ScoreQuantiles(std::vector<double> knots) : knots_(std::move(knots)) {}

ScoreQuantiles ScoreQuantiles::of(std::vector<double> scores) {
  if (scores.empty()) return {};
  std::sort(scores.begin(), scores.end());
  std::vector<double> knots(101);
  const double last = static_cast<double>(scores.size() - 1);
  for (int q = 0; q <= 100; ++q) {
    const double at = last * q / 100.0;
    const auto lo = static_cast<std::size_t>(std::floor(at));
    const auto hi = std::min(lo + 1, scores.size() - 1);
    knots[static_cast<std::size_t>(q)] =
        scores[lo] + (at - static_cast<double>(lo)) * (scores[hi] - scores[lo]);
  }
  return ScoreQuantiles(std::move(knots));
}

double ScoreQuantiles::share(double score) const {
  if (knots_.empty()) return 0;
  const double top = knots_.back();
  if (score >= top) {
    double spread = top - knots_[knots_.size() / 2];
    if (!(spread > 0)) spread = std::max(std::abs(top), 1e-6);
    return 1.0 + (score - top) / spread;
  }
  if (score < knots_.front()) return 0;
  const auto j = static_cast<std::size_t>(std::upper_bound(knots_.begin(), knots_.end(), score) -
                                          knots_.begin() - 1);
  const double width = knots_[j + 1] - knots_[j];
  const double frac = width > 0 ? (score - knots_[j]) / width : 0;
  return (static_cast<double>(j) + frac) / static_cast<double>(knots_.size() - 1);
}

double ScoreQuantiles::valueAt(double share) const {
  const double at = std::clamp(share, 0.0, 1.0) * static_cast<double>(knots_.size() - 1);
  const auto lo = static_cast<std::size_t>(std::floor(at));
  const auto hi = std::min(lo + 1, knots_.size() - 1);
  return knots_[lo] + (at - static_cast<double>(lo)) * (knots_[hi] - knots_[lo]);
}

namespace {

// Each signal's own score per window; empty for a signal the model lacks (or, for the feature
// density, when no features are given).
struct SignalScores {
  std::vector<double> terrain, feature, waveform;
};

SignalScores densityScores(const NoveltyModel& m, const float* windows, int count,
                           const FeatureMatrix* features) {
  SignalScores d;
  if (m.density) d.terrain = m.density->score(windows, count);
  if (m.feature_density && features && features->rows() == count)
    d.feature = m.feature_density->score(*features);
  if (m.waveform) d.waveform = m.waveform->score(windows, count);
  return d;
}

Eigen::VectorXf asFloats(const std::vector<double>& v) {
  return Eigen::Map<const Eigen::VectorXd>(v.data(), static_cast<Eigen::Index>(v.size()))
      .cast<float>();
}

// -log of a share's upper tail, 1 - share, continued past 1 - kTailEdge as an exponential tail
// with the same value and slope: finite and increasing for every share.
double tailSurprise(double share) {
  constexpr double kTailEdge = 0.01;  // one knot's step of ScoreQuantiles
  if (share <= 1.0 - kTailEdge) return -std::log(1.0 - std::max(share, 0.0));
  return -std::log(kTailEdge) + (share - (1.0 - kTailEdge)) / kTailEdge;
}

// A waveform score's share among validation windows of the predicted class, or among all of them
// where that class has no quantiles of its own.
double waveformShare(const NoveltyModel& m, int predicted, double score) {
  const auto k = static_cast<std::size_t>(predicted);
  if (predicted >= 0 && k < m.waveform_class_scores.size() && !m.waveform_class_scores[k].empty())
    return m.waveform_class_scores[k].share(score);
  return m.waveform_scores.share(score);
}

// Per window, its signals' shares among validation windows combined by the model's rule;
// `entropy(i)` is window i's predictive entropy [nats], `predicted(i)` its predicted class.
template <typename Entropy, typename Predicted>
std::vector<double> combinedStatistic(const NoveltyModel& m, const Entropy& entropy,
                                      const Predicted& predicted, const SignalScores& d,
                                      int count) {
  const bool fisher = m.combination == NoveltyCombination::kFisher;
  std::vector<double> out(static_cast<std::size_t>(count));
  for (int i = 0; i < count; ++i) {
    const auto k = static_cast<std::size_t>(i);
    double statistic = 0;
    const auto add = [&](double share) {
      statistic = fisher ? statistic + tailSurprise(share) : std::max(statistic, share);
    };
    add(m.entropy.share(entropy(i)));
    if (!d.terrain.empty()) add(m.density_scores.share(d.terrain[k]));
    if (!d.feature.empty()) add(m.feature_scores.share(d.feature[k]));
    if (!d.waveform.empty()) add(waveformShare(m, predicted(i), d.waveform[k]));
    out[k] = statistic;
  }
  return out;
}

Eigen::VectorXf combined(const NoveltyModel& m, const Prediction& prediction, const SignalScores& d,
                         int count) {
  const auto statistic = combinedStatistic(
      m, [&prediction](int i) { return prediction.predictive_entropy[i]; },
      [&prediction](int i) {
        return prediction.mean_probabilities.rows() > i ? prediction.predictedClass(i) : -1;
      },
      d, count);
  return (asFloats(statistic).array() / static_cast<float>(m.threshold)).matrix();
}

}  // namespace

Eigen::VectorXf NoveltyModel::score(const Prediction& prediction, const float* windows, int count,
                                    const FeatureMatrix* features) const {
  return combined(*this, prediction, densityScores(*this, windows, count, features), count);
}

void NoveltyModel::annotate(Prediction& prediction, const float* windows, int count,
                            const FeatureMatrix* features) const {
  const auto d = densityScores(*this, windows, count, features);
  prediction.novelty_score = combined(*this, prediction, d, count);
  prediction.terrain_density_nll = asFloats(d.terrain);
  prediction.feature_density_nll = asFloats(d.feature);
  prediction.waveform_residual = asFloats(d.waveform);
}

absl::StatusOr<NoveltyModel> NoveltyModel::fit(
    const WindowBatch& train, const WindowBatch& validation, const std::vector<double>& h,
    int classes, double false_alarm, const FeatureMatrix* train_features,
    const FeatureMatrix* validation_features, const std::vector<std::int32_t>* predicted) {
  if (validation.count == 0 || h.size() != static_cast<std::size_t>(validation.count)) {
    return absl::FailedPreconditionError(
        "novelty needs validation windows (known terrain) with their predictive entropy");
  }
  if (auto s = checkFalseAlarm(false_alarm); !s.ok()) return s;
  NoveltyModel m;
  m.false_alarm = false_alarm;
  m.combination = NoveltyCombination::kFisher;
  auto density = TerrainDensity::fit(train, classes);
  if (!density.ok()) return density.status();
  m.density = std::move(*density);
  m.entropy = ScoreQuantiles::of(h);
  if (train_features && validation_features && validation_features->rows() == validation.count) {
    auto features = FeatureDensity::fit(*train_features, train.labels, classes);
    if (!features.ok()) return features.status();
    m.feature_density = std::move(*features);
  }
  auto waveform = WaveformModel::fit(train);
  if (!waveform.ok()) return waveform.status();
  m.waveform = std::move(*waveform);
  const auto d = densityScores(m, validation.data.data(), validation.count, validation_features);
  m.density_scores = ScoreQuantiles::of(d.terrain);
  if (!d.feature.empty()) m.feature_scores = ScoreQuantiles::of(d.feature);
  m.waveform_scores = ScoreQuantiles::of(d.waveform);
  const bool per_class = predicted && predicted->size() == d.waveform.size();
  if (per_class) {
    std::vector<std::vector<double>> by_class(static_cast<std::size_t>(classes));
    for (std::size_t i = 0; i < d.waveform.size(); ++i) {
      const auto k = static_cast<std::size_t>((*predicted)[i]);
      if (k < by_class.size()) by_class[k].push_back(d.waveform[i]);
    }
    for (auto& scores : by_class) {
      const bool enough = static_cast<int>(scores.size()) >= kMinClassWindows;
      m.waveform_class_scores.push_back(enough ? ScoreQuantiles::of(std::move(scores))
                                               : ScoreQuantiles());
    }
  }
  auto statistic = combinedStatistic(
      m, [&h](int i) { return h[static_cast<std::size_t>(i)]; },
      [&](int i) { return per_class ? (*predicted)[static_cast<std::size_t>(i)] : -1; }, d,
      validation.count);
  m.statistic_scores = ScoreQuantiles::of(statistic);
  m.threshold = std::max(upperQuantile(std::move(statistic), false_alarm), 1e-9);
  return m;
}

absl::Status NoveltyModel::setFalseAlarm(double share) {
  if (auto s = checkFalseAlarm(share); !s.ok()) return s;
  if (statistic_scores.empty()) {
    return absl::FailedPreconditionError(
        "this bundle's novelty model keeps no quantiles of its validation statistic (written "
        "before session 27): retrain it with --novelty-false-alarm to set another share");
  }
  threshold = std::max(statistic_scores.valueAt(1.0 - share), 1e-9);
  false_alarm = share;
  return absl::OkStatus();
}

NoveltyModel NoveltyModel::entropyOnly(double threshold_nats) {
  NoveltyModel m;
  m.entropy = ScoreQuantiles({threshold_nats});
  m.threshold = 1.0;
  return m;
}

std::optional<double> NoveltyModel::entropyThresholdNats() const {
  if (density || entropy.knots().size() != 1) return std::nullopt;
  return entropy.knots().front();
}

}  // namespace regolith::classifier
