#pragma once
// Typed hyperparameters and their unit-hypercube encoding (as ConfigSpace / HpBandSter encode
// them, so BOHB's kernel density estimates work on [0, 1] for every numeric dimension).

#include <cstdint>
#include <map>
#include <random>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace regolith::tuning {

enum class ParameterType { kInt, kFloat, kLogFloat, kCategorical };

struct Parameter {
  std::string name;
  ParameterType type = ParameterType::kFloat;
  double low = 0, high = 1;          // inclusive bounds (numeric types)
  std::vector<std::string> choices;  // categorical
  // Conditional: active only when the int parameter `parent` is >= `parent_at_least`
  // (e.g. filters_3 only when conv_layers >= 3). Empty parent: always active.
  std::string parent;
  int parent_at_least = 0;
};

// Encoded configuration: numeric dimensions in [0, 1] (ints as the centre of their cell, logs in
// log space), categorical dimensions as the choice index, inactive dimensions NaN.
using Vector = std::vector<double>;

// Decoded configuration: the active parameters only.
struct Config {
  std::map<std::string, double> numbers;  // ints are whole numbers
  std::map<std::string, std::string> categories;
  double number(const std::string& name, double fallback) const;
  std::string category(const std::string& name, const std::string& fallback) const;
};

class SearchSpace {
 public:
  // InvalidArgument naming the parameter: duplicate, empty name, low > high, log bound <= 0,
  // no choices, unknown or non-int parent, a parent declared after its child.
  absl::Status add(Parameter p);
  absl::Status validate() const;

  const std::vector<Parameter>& parameters() const { return params_; }
  int dimensions() const { return static_cast<int>(params_.size()); }
  // 0 for numeric dimensions, the number of choices for categorical ones (HpBandSter's vartypes).
  std::vector<int> levels() const;

  Vector sampleUniform(std::mt19937_64& rng) const;
  // Marks the dimensions whose parent condition fails as inactive (NaN).
  void deactivateInactive(Vector& v) const;
  Config decode(const Vector& v) const;

  // The paper's Table 1 space for an architecture: layers 1-3 with per-layer filters 16-128 and
  // kernels 4-16 (cnn, cnn-lstm), max-pool 2-8, LSTM cells 8-128 per layer (lstm, cnn-lstm),
  // batch 16-64, dropout 0-0.5; the fixed-width TSC nets tune batch, dropout and learning rate.
  static absl::StatusOr<SearchSpace> paperSpace(const std::string& architecture);

  // YAML override of a base space:
  //   parameters:            # added or replacing the same name
  //     - {name: dropout, type: float, low: 0.1, high: 0.4}
  //     - {name: learning_rate, type: log-float, low: 1e-4, high: 1e-1}
  //   remove: [pool]
  // Names must be in `known` (what the trainer understands).
  static absl::StatusOr<SearchSpace> fromYaml(const std::string& path, const SearchSpace& base,
                                              const std::vector<std::string>& known);

 private:
  std::vector<Parameter> params_;
};

const char* parameterTypeName(ParameterType t);

}  // namespace regolith::tuning
