#include "regolith/tuning/SearchSpace.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace regolith::tuning {
namespace {

int indexOf(const std::vector<Parameter>& ps, const std::string& name) {
  for (std::size_t i = 0; i < ps.size(); ++i) {
    if (ps[i].name == name) return static_cast<int>(i);
  }
  return -1;
}

absl::StatusOr<ParameterType> typeFromName(const std::string& s) {
  if (s == "int") return ParameterType::kInt;
  if (s == "float") return ParameterType::kFloat;
  if (s == "log-float") return ParameterType::kLogFloat;
  if (s == "categorical") return ParameterType::kCategorical;
  return absl::InvalidArgumentError(
      absl::StrCat("type '", s, "' is not int, float, log-float or categorical"));
}

double decodeNumber(const Parameter& p, double u) {
  u = std::clamp(u, 0.0, 1.0);
  switch (p.type) {
    case ParameterType::kInt: {
      const double cells = p.high - p.low + 1;
      return std::min(p.high, p.low + std::floor(u * cells));
    }
    case ParameterType::kLogFloat:
      return std::exp(std::log(p.low) + u * (std::log(p.high) - std::log(p.low)));
    default:
      return p.low + u * (p.high - p.low);
  }
}

}  // namespace

const char* parameterTypeName(ParameterType t) {
  switch (t) {
    case ParameterType::kInt:
      return "int";
    case ParameterType::kFloat:
      return "float";
    case ParameterType::kLogFloat:
      return "log-float";
    case ParameterType::kCategorical:
      return "categorical";
  }
  return "?";
}

double Config::number(const std::string& name, double fallback) const {
  const auto it = numbers.find(name);
  return it == numbers.end() ? fallback : it->second;
}

std::string Config::category(const std::string& name, const std::string& fallback) const {
  const auto it = categories.find(name);
  return it == categories.end() ? fallback : it->second;
}

absl::Status SearchSpace::add(Parameter p) {
  const auto bad = [&](const std::string& why) {
    return absl::InvalidArgumentError(absl::StrCat("parameter '", p.name, "': ", why));
  };
  if (p.name.empty()) return absl::InvalidArgumentError("parameter with an empty name");
  if (indexOf(params_, p.name) >= 0) return bad("declared twice");
  if (p.type == ParameterType::kCategorical) {
    if (p.choices.empty()) return bad("categorical needs at least one choice");
  } else {
    if (!(std::isfinite(p.low) && std::isfinite(p.high)) || p.low > p.high) {
      return bad(absl::StrCat("low (", p.low, ") must be <= high (", p.high, ")"));
    }
    if (p.type == ParameterType::kLogFloat && p.low <= 0) return bad("log-float needs low > 0");
    if (p.type == ParameterType::kInt &&
        (p.low != std::floor(p.low) || p.high != std::floor(p.high))) {
      return bad("int bounds must be whole numbers");
    }
  }
  if (!p.parent.empty()) {
    const int parent = indexOf(params_, p.parent);
    if (parent < 0) return bad(absl::StrCat("parent '", p.parent, "' is not declared before it"));
    if (params_[parent].type != ParameterType::kInt) {
      return bad(absl::StrCat("parent '", p.parent, "' must be an int parameter"));
    }
  }
  params_.push_back(std::move(p));
  return absl::OkStatus();
}

absl::Status SearchSpace::validate() const {
  if (params_.empty()) return absl::InvalidArgumentError("the search space is empty");
  return absl::OkStatus();
}

std::vector<int> SearchSpace::levels() const {
  std::vector<int> out;
  for (const auto& p : params_) {
    out.push_back(p.type == ParameterType::kCategorical ? static_cast<int>(p.choices.size()) : 0);
  }
  return out;
}

Vector SearchSpace::sampleUniform(std::mt19937_64& rng) const {
  std::uniform_real_distribution<double> unit(0, 1);
  Vector v;
  for (const auto& p : params_) {
    if (p.type == ParameterType::kCategorical) {
      v.push_back(static_cast<double>(
          std::uniform_int_distribution<int>(0, static_cast<int>(p.choices.size()) - 1)(rng)));
    } else {
      v.push_back(unit(rng));
    }
  }
  deactivateInactive(v);
  return v;
}

void SearchSpace::deactivateInactive(Vector& v) const {
  for (std::size_t i = 0; i < params_.size(); ++i) {
    const auto& p = params_[i];
    if (p.parent.empty()) continue;
    const int parent = indexOf(params_, p.parent);
    const double pv = v[static_cast<std::size_t>(parent)];
    if (std::isnan(pv) ||
        decodeNumber(params_[static_cast<std::size_t>(parent)], pv) < p.parent_at_least) {
      v[i] = std::nan("");
    }
  }
}

Config SearchSpace::decode(const Vector& v) const {
  Config c;
  for (std::size_t i = 0; i < params_.size(); ++i) {
    if (std::isnan(v[i])) continue;
    const auto& p = params_[i];
    if (p.type == ParameterType::kCategorical) {
      const auto k =
          std::clamp<long>(std::lround(v[i]), 0, static_cast<long>(p.choices.size()) - 1);
      c.categories[p.name] = p.choices[static_cast<std::size_t>(k)];
    } else {
      c.numbers[p.name] = decodeNumber(p, v[i]);
    }
  }
  return c;
}

absl::StatusOr<SearchSpace> SearchSpace::paperSpace(const std::string& a) {
  SearchSpace s;
  const auto num = [&](const std::string& name, ParameterType t, double lo, double hi,
                       const std::string& parent = "", int at_least = 0) {
    Parameter p;
    p.name = name, p.type = t, p.low = lo, p.high = hi, p.parent = parent;
    p.parent_at_least = at_least;
    return s.add(p);
  };
  absl::Status st;
  const auto keep = [&](absl::Status x) {
    if (st.ok()) st = x;
  };
  const bool conv = a == "cnn" || a == "cnn-lstm", lstm = a == "lstm" || a == "cnn-lstm";
  if (conv || lstm) {
    // cnn-lstm: n conv blocks then n LSTM layers, one layer count for both.
    const std::string layers = a == "cnn" ? "conv_layers" : a == "lstm" ? "lstm_layers" : "layers";
    keep(num(layers, ParameterType::kInt, 1, 3));
    for (int k = 1; k <= 3; ++k) {
      const std::string parent = k == 1 ? "" : layers;
      if (conv) {
        keep(num(absl::StrCat("filters_", k), ParameterType::kInt, 16, 128, parent, k));
        keep(num(absl::StrCat("kernel_", k), ParameterType::kInt, 4, 16, parent, k));
      }
      if (lstm) keep(num(absl::StrCat("lstm_units_", k), ParameterType::kInt, 8, 128, parent, k));
    }
    if (conv) keep(num("pool", ParameterType::kInt, 2, 8));
  } else if (a == "fcn" || a == "resnet" || a == "encoder") {
    keep(num("learning_rate", ParameterType::kLogFloat, 1e-4, 1e-1));
  } else {
    return absl::InvalidArgumentError(absl::StrCat("no search space for architecture '", a, "'"));
  }
  keep(num("batch_size", ParameterType::kInt, 16, 64));
  keep(num("dropout", ParameterType::kFloat, 0, 0.5));
  if (!st.ok()) return st;
  return s;
}

absl::StatusOr<SearchSpace> SearchSpace::fromYaml(const std::string& path, const SearchSpace& base,
                                                  const std::vector<std::string>& known) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.what()));
  }
  std::vector<Parameter> params = base.params_;
  if (!root.IsMap() && !root.IsNull()) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": expected a mapping"));
  }
  try {
    if (root["remove"]) {
      for (const auto& n : root["remove"]) {
        const auto name = n.as<std::string>();
        const int i = indexOf(params, name);
        if (i < 0) {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": remove: '", name, "' is not in the search space"));
        }
        params.erase(params.begin() + i);
      }
    }
    if (root["parameters"]) {
      int row = 0;
      for (const auto& n : root["parameters"]) {
        ++row;
        Parameter p;
        if (!n["name"] || !n["type"]) {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": parameters[", row - 1, "] needs 'name' and 'type'"));
        }
        p.name = n["name"].as<std::string>();
        if (std::find(known.begin(), known.end(), p.name) == known.end()) {
          return absl::InvalidArgumentError(absl::StrCat(path, ": unknown parameter '", p.name,
                                                         "' (known: ", absl::StrJoin(known, ", "),
                                                         ")"));
        }
        auto t = typeFromName(n["type"].as<std::string>());
        if (!t.ok())
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": ", p.name, ": ", t.status().message()));
        p.type = *t;
        if (n["low"]) p.low = n["low"].as<double>();
        if (n["high"]) p.high = n["high"].as<double>();
        if (n["choices"]) p.choices = n["choices"].as<std::vector<std::string>>();
        if (n["parent"]) p.parent = n["parent"].as<std::string>();
        if (n["at_least"]) p.parent_at_least = n["at_least"].as<int>();
        const int i = indexOf(params, p.name);
        if (i >= 0) {
          params[static_cast<std::size_t>(i)] = p;
        } else {
          params.push_back(p);
        }
      }
    }
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.what()));
  }
  SearchSpace out;
  for (auto& p : params) {
    if (auto s = out.add(p); !s.ok())
      return absl::InvalidArgumentError(absl::StrCat(path, ": ", s.message()));
  }
  if (auto s = out.validate(); !s.ok())
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", s.message()));
  return out;
}

}  // namespace regolith::tuning
