#include "regolith/tuning/Bohb.h"

#include <algorithm>
#include <cmath>
#include <numeric>

namespace regolith::tuning {
namespace {

constexpr double kInvSqrt2Pi = 0.39894228040143267794;

// Standard normal CDF and its inverse (Acklam's rational approximation, refined by one Newton
// step) for truncated-normal sampling by inversion.
double normalCdf(double x) { return 0.5 * std::erfc(-x / std::sqrt(2.0)); }

double normalQuantile(double p) {
  p = std::clamp(p, 1e-300, 1 - 1e-16);
  static const double a[] = {-3.969683028665376e+01, 2.209460984245205e+02,  -2.759285104469687e+02,
                             1.383577518672690e+02,  -3.066479806614716e+01, 2.506628277459239e+00};
  static const double b[] = {-5.447609879822406e+01, 1.615858368580409e+02, -1.556989798598866e+02,
                             6.680131188771972e+01, -1.328068155288572e+01};
  static const double c[] = {-7.784894002430293e-03, -3.223964580411365e-01, -2.400758277161838e+00,
                             -2.549732539343734e+00, 4.374664141464968e+00,  2.938163982698783e+00};
  static const double d[] = {7.784695709041462e-03, 3.224671290700398e-01, 2.445134137142996e+00,
                             3.754408661907416e+00};
  double x;
  if (p < 0.02425) {
    const double q = std::sqrt(-2 * std::log(p));
    x = (((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  } else if (p <= 1 - 0.02425) {
    const double q = p - 0.5, r = q * q;
    x = (((((a[0] * r + a[1]) * r + a[2]) * r + a[3]) * r + a[4]) * r + a[5]) * q /
        (((((b[0] * r + b[1]) * r + b[2]) * r + b[3]) * r + b[4]) * r + 1);
  } else {
    const double q = std::sqrt(-2 * std::log(1 - p));
    x = -(((((c[0] * q + c[1]) * q + c[2]) * q + c[3]) * q + c[4]) * q + c[5]) /
        ((((d[0] * q + d[1]) * q + d[2]) * q + d[3]) * q + 1);
  }
  const double e = normalCdf(x) - p;
  return x - e * std::sqrt(2 * M_PI) * std::exp(x * x / 2);
}

// N(mean, sd) truncated to [0, 1].
double truncatedNormal(double mean, double sd, std::mt19937_64& rng) {
  const double lo = normalCdf((0 - mean) / sd), hi = normalCdf((1 - mean) / sd);
  const double u = std::uniform_real_distribution<double>(lo, hi)(rng);
  return std::clamp(mean + sd * normalQuantile(u), 0.0, 1.0);
}

}  // namespace

KernelDensity::KernelDensity(std::vector<Vector> data, std::vector<int> levels,
                             double min_bandwidth)
    : data_(std::move(data)), levels_(std::move(levels)) {
  const std::size_t n = data_.size(), d = levels_.size();
  // statsmodels' normal_reference: 1.06 * std (ddof 0) * n^(-1 / (4 + d)), every variable type.
  const double factor = 1.06 * std::pow(static_cast<double>(n), -1.0 / (4.0 + d));
  for (std::size_t j = 0; j < d; ++j) {
    double mean = 0, var = 0;
    for (const auto& row : data_) mean += row[j];
    mean /= static_cast<double>(n);
    for (const auto& row : data_) var += (row[j] - mean) * (row[j] - mean);
    bw_.push_back(std::max(min_bandwidth, factor * std::sqrt(var / static_cast<double>(n))));
  }
}

double KernelDensity::pdf(const Vector& x) const {
  double sum = 0;
  for (const auto& row : data_) {
    double k = 1;
    for (std::size_t j = 0; j < levels_.size(); ++j) {
      if (levels_[j] == 0) {
        const double u = (x[j] - row[j]) / bw_[j];
        k *= kInvSqrt2Pi * std::exp(-0.5 * u * u) / bw_[j];
      } else {
        // Aitchison-Aitken: 1 - lambda on the datum's level, lambda / (c - 1) elsewhere.
        const double lambda = bw_[j], c = levels_[j];
        k *= std::lround(x[j]) == std::lround(row[j]) ? 1 - lambda : lambda / std::max(1.0, c - 1);
      }
    }
    sum += k;
  }
  return sum / static_cast<double>(data_.size());
}

BohbSampler::BohbSampler(const SearchSpace& space, BohbOptions options)
    : space_(space), options_(options), levels_(space.levels()) {
  const int d = space.dimensions();
  if (options_.min_points_in_model < d + 1) options_.min_points_in_model = d + 1;
}

std::optional<double> BohbSampler::modelBudget() const {
  if (models_.empty()) return std::nullopt;
  return models_.rbegin()->first;
}

void BohbSampler::observe(const Vector& config, double budget, double loss, std::mt19937_64& rng) {
  if (!std::isfinite(loss)) loss = INFINITY;
  // HpBandSter: nothing is recorded for budgets below the largest one with a model.
  if (!models_.empty() && models_.rbegin()->first > budget) return;
  configs_[budget].push_back(config);
  losses_[budget].push_back(loss);
  if (static_cast<int>(configs_[budget].size()) <= options_.min_points_in_model - 1) return;
  refit(budget, rng);
}

std::vector<Vector> BohbSampler::impute(std::vector<Vector> rows, std::mt19937_64& rng) const {
  const std::vector<Vector> original = rows;
  for (auto& row : rows) {
    for (std::size_t j = 0; j < row.size(); ++j) {
      if (!std::isnan(row[j])) continue;
      std::vector<std::size_t> donors;
      for (std::size_t i = 0; i < original.size(); ++i) {
        if (!std::isnan(original[i][j])) donors.push_back(i);
      }
      if (!donors.empty()) {
        // One donor fills every dimension it has that this row lacks (as HpBandSter).
        const auto& donor =
            original[donors[std::uniform_int_distribution<std::size_t>(0, donors.size() - 1)(rng)]];
        for (std::size_t k = j; k < row.size(); ++k) {
          if (std::isnan(row[k])) row[k] = donor[k];
        }
      } else if (levels_[j] == 0) {
        row[j] = std::uniform_real_distribution<double>(0, 1)(rng);
      } else {
        row[j] = std::uniform_int_distribution<int>(0, levels_[j] - 1)(rng);
      }
    }
  }
  return rows;
}

void BohbSampler::refit(double budget, std::mt19937_64& rng) {
  const auto& configs = configs_[budget];
  const auto& losses = losses_[budget];
  const int n = static_cast<int>(configs.size()), d = space_.dimensions();
  const int n_good = std::max(options_.min_points_in_model,
                              static_cast<int>(std::floor(options_.top_n_percent * n / 100)));
  const int n_bad =
      std::max(options_.min_points_in_model,
               static_cast<int>(std::floor((100 - options_.top_n_percent) * n / 100)));
  std::vector<int> order(static_cast<std::size_t>(n));
  std::iota(order.begin(), order.end(), 0);
  std::stable_sort(order.begin(), order.end(), [&](int a, int b) { return losses[a] < losses[b]; });
  std::vector<Vector> good, bad;
  for (int i = 0; i < n; ++i) {
    if (i < n_good) {
      good.push_back(configs[order[i]]);
    } else if (i < n_good + n_bad) {
      bad.push_back(configs[order[i]]);
    }
  }
  if (static_cast<int>(good.size()) <= d || static_cast<int>(bad.size()) <= d) return;
  good = impute(std::move(good), rng);
  bad = impute(std::move(bad), rng);
  models_.insert_or_assign(budget,
                           Model{KernelDensity(std::move(good), levels_, options_.min_bandwidth),
                                 KernelDensity(std::move(bad), levels_, options_.min_bandwidth)});
}

Vector BohbSampler::sample(std::mt19937_64& rng, bool* model_based) const {
  std::uniform_real_distribution<double> unit(0, 1);
  if (model_based) *model_based = false;
  if (models_.empty() || unit(rng) < options_.random_fraction) return space_.sampleUniform(rng);
  const Model& m = models_.rbegin()->second;
  double best = INFINITY;
  Vector best_vector;
  const auto& good = m.good.data();
  for (int i = 0; i < options_.num_samples; ++i) {
    const auto& datum = good[std::uniform_int_distribution<std::size_t>(0, good.size() - 1)(rng)];
    Vector v(datum.size());
    for (std::size_t j = 0; j < datum.size(); ++j) {
      const double bw = std::max(m.good.bandwidths()[j], options_.min_bandwidth);
      if (levels_[j] == 0) {
        v[j] = truncatedNormal(datum[j], options_.bandwidth_factor * bw, rng);
      } else {
        v[j] = unit(rng) < 1 - bw ? std::round(datum[j])
                                  : std::uniform_int_distribution<int>(0, levels_[j] - 1)(rng);
      }
    }
    const double l = m.good.pdf(v), g = m.bad.pdf(v);
    const double value = std::max(1e-32, g) / std::max(l, 1e-32);
    if (value < best) {
      best = value;
      best_vector = v;
    }
  }
  if (best_vector.empty()) return space_.sampleUniform(rng);
  space_.deactivateInactive(best_vector);
  if (model_based) *model_based = true;
  return best_vector;
}

}  // namespace regolith::tuning
