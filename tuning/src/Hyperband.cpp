#include "regolith/tuning/Hyperband.h"

#include <cmath>

#include "absl/strings/str_cat.h"

namespace regolith::tuning {

double Bracket::totalBudget() const {
  double total = 0;
  for (const auto& r : rungs) total += r.configs * r.budget;
  return total;
}

absl::StatusOr<std::vector<Bracket>> hyperbandBrackets(double min_budget, double max_budget,
                                                       double eta) {
  if (!(min_budget > 0) || !(max_budget >= min_budget)) {
    return absl::InvalidArgumentError(absl::StrCat("budgets: need 0 < min-budget (", min_budget,
                                                   ") <= max-budget (", max_budget, ")"));
  }
  if (!(eta > 1)) return absl::InvalidArgumentError(absl::StrCat("eta must be > 1, got ", eta));
  // HpBandSter: max_SH_iter = -int(log(min/max) / log(eta)) + 1 (int truncates toward zero).
  const int brackets = -static_cast<int>(std::log(min_budget / max_budget) / std::log(eta)) + 1;
  std::vector<Bracket> out;
  for (int i = 0; i < brackets; ++i) {
    Bracket b;
    b.s = brackets - 1 - i;
    const double n0 =
        std::floor(std::floor(static_cast<double>(brackets) / (b.s + 1)) * std::pow(eta, b.s));
    for (int k = 0; k <= b.s; ++k) {
      Rung r;
      r.configs = std::max(static_cast<int>(n0 * std::pow(eta, -k)), 1);
      r.budget = max_budget * std::pow(eta, -(b.s - k));
      b.rungs.push_back(r);
    }
    out.push_back(b);
  }
  return out;
}

const Bracket& bracketOfIteration(const std::vector<Bracket>& brackets, int iteration) {
  return brackets[static_cast<std::size_t>(iteration) % brackets.size()];
}

}  // namespace regolith::tuning
