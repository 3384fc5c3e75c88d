// Scoring novelty: ranks against validation windows and the combined threshold (the
// densities themselves are in Densities.cpp).
#include "regolith/classifier/Novelty.h"

#include <algorithm>
#include <cmath>
#include <vector>

#include "absl/strings/str_cat.h"

namespace regolith::classifier {
namespace {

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

Eigen::VectorXf NoveltyModel::score(const Prediction& prediction, const float* windows, int count,
                                    const FeatureMatrix* features) const {
  Prediction annotated = prediction;
  annotate(annotated, windows, count, features);
  return annotated.novelty_score;
}

void NoveltyModel::annotate(Prediction& prediction, const float* windows, int count,
                            const FeatureMatrix* features) const {
  const auto asFloats = [count](const std::vector<double>& v) {
    Eigen::VectorXf f(count);
    for (int i = 0; i < count; ++i) f[i] = static_cast<float>(v[static_cast<std::size_t>(i)]);
    return f;
  };
  std::vector<double> feature_score;
  prediction.feature_density_nll.resize(0);
  if (feature_density && features && features->rows() == count) {
    feature_score = feature_density->score(*features);
    prediction.feature_density_nll = asFloats(feature_score);
  }
  std::vector<double> density_score;
  prediction.terrain_density_nll.resize(0);
  if (density) {
    density_score = density->score(windows, count);
    prediction.terrain_density_nll = asFloats(density_score);
  }
  Eigen::VectorXf& out = prediction.novelty_score;
  out.resize(count);
  for (int i = 0; i < count; ++i) {
    double s = entropy.share(prediction.predictive_entropy[i]);
    if (density) s = std::max(s, density_scores.share(density_score[static_cast<std::size_t>(i)]));
    if (!feature_score.empty())
      s = std::max(s, feature_scores.share(feature_score[static_cast<std::size_t>(i)]));
    out[i] = static_cast<float>(s / threshold);
  }
}

absl::StatusOr<NoveltyModel> NoveltyModel::fit(const WindowBatch& train,
                                               const WindowBatch& validation,
                                               const std::vector<double>& h, int classes,
                                               double false_alarm,
                                               const FeatureMatrix* train_features,
                                               const FeatureMatrix* validation_features) {
  if (validation.count == 0 || h.size() != static_cast<std::size_t>(validation.count)) {
    return absl::FailedPreconditionError(
        "novelty needs validation windows (known terrain) with their predictive entropy");
  }
  NoveltyModel m;
  auto density = TerrainDensity::fit(train, classes);
  if (!density.ok()) return density.status();
  m.density = std::move(*density);
  m.entropy = ScoreQuantiles::of(h);
  const auto d = m.density->score(validation.data.data(), validation.count);
  m.density_scores = ScoreQuantiles::of(d);
  std::vector<double> fd;
  if (train_features && validation_features && validation_features->rows() == validation.count) {
    auto features = FeatureDensity::fit(*train_features, train.labels, classes);
    if (!features.ok()) return features.status();
    m.feature_density = std::move(*features);
    fd = m.feature_density->score(*validation_features);
    m.feature_scores = ScoreQuantiles::of(fd);
  }
  std::vector<double> combined(static_cast<std::size_t>(validation.count));
  for (int i = 0; i < validation.count; ++i) {
    const auto k = static_cast<std::size_t>(i);
    combined[k] = std::max(m.entropy.share(h[k]), m.density_scores.share(d[k]));
    if (!fd.empty()) combined[k] = std::max(combined[k], m.feature_scores.share(fd[k]));
  }
  m.threshold = std::max(upperQuantile(std::move(combined), false_alarm), 1e-9);
  return m;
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
