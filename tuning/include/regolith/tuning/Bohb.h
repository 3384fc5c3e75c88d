#pragma once
// BOHB's model-based configuration sampler (Falkner et al. 2018), as HpBandSter's
// config_generators/bohb.py does it:
//  - results are kept per budget; a model is (re)built for a budget once it has more than
//    min_points_in_model (default d + 1) results and no larger budget has a model yet;
//  - good = the best max(min_points, 15 % of N) results, bad = the next max(min_points, 85 % of N);
//    each side needs more rows than dimensions; inactive (NaN) dimensions are imputed from a
//    random row of the same side where the dimension is active, else uniformly;
//  - product kernel densities: Gaussian for numeric dimensions, Aitchison-Aitken for categorical
//    ones, bandwidths by statsmodels' normal reference rule 1.06 * std * n^(-1 / (4 + d)),
//    clipped below at min_bandwidth (1e-3);
//  - a sample is random with probability random_fraction (1/3), else the best of num_samples (64)
//    candidates drawn around random good points (truncated normal with bandwidth x
//    bandwidth_factor (3) on [0, 1]; categorical: keep with probability 1 - bw, else uniform),
//    ranked by max(1e-32, g(x)) / max(l(x), 1e-32) using the largest budget's model.
// Failed runs count with loss +inf (bad), as in HpBandSter.
// One deliberate difference: HpBandSter's imputation loop tests `np.any(nan_indices)`, which
// skips a NaN in dimension 0; here every NaN is imputed.

#include <map>
#include <optional>
#include <random>
#include <vector>

#include "regolith/tuning/SearchSpace.h"

namespace regolith::tuning {

struct BohbOptions {
  double top_n_percent = 15;
  int num_samples = 64;
  double random_fraction = 1.0 / 3.0;
  double bandwidth_factor = 3;
  double min_bandwidth = 1e-3;
  int min_points_in_model = 0;  // 0: dimensions + 1
};

// Product-kernel density over encoded vectors.
class KernelDensity {
 public:
  KernelDensity(std::vector<Vector> data, std::vector<int> levels, double min_bandwidth);
  double pdf(const Vector& x) const;
  const std::vector<Vector>& data() const { return data_; }
  const std::vector<double>& bandwidths() const { return bw_; }

 private:
  std::vector<Vector> data_;
  std::vector<int> levels_;
  std::vector<double> bw_;
};

class BohbSampler {
 public:
  BohbSampler(const SearchSpace& space, BohbOptions options);

  // Records a finished run; loss NaN or +/-inf counts as +inf.
  void observe(const Vector& config, double budget, double loss, std::mt19937_64& rng);
  // A new configuration; `model_based` says whether the model picked it.
  Vector sample(std::mt19937_64& rng, bool* model_based = nullptr) const;

  std::optional<double> modelBudget() const;

 private:
  struct Model {
    KernelDensity good, bad;
  };
  void refit(double budget, std::mt19937_64& rng);
  std::vector<Vector> impute(std::vector<Vector> rows, std::mt19937_64& rng) const;

  const SearchSpace& space_;
  BohbOptions options_;
  std::vector<int> levels_;
  std::map<double, std::vector<Vector>> configs_;
  std::map<double, std::vector<double>> losses_;
  std::map<double, Model> models_;
};

}  // namespace regolith::tuning
