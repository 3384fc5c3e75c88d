#include "regolith/tuning/Hyperband.h"

#include <cmath>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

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

absl::StatusOr<std::string> describeSchedule(double min_budget, double max_budget, double eta,
                                         int iterations) {
  auto brackets = hyperbandBrackets(min_budget, max_budget, eta);
  if (!brackets.ok()) return brackets.status();
  std::ostringstream out;
  out << absl::StrFormat("Hyperband brackets for budgets %.4g..%.4g, eta %.4g (%d brackets):\n",
                         min_budget, max_budget, eta, brackets->size());
  double cycle = 0;
  for (const auto& b : *brackets) {
    out << absl::StrFormat("  s = %d:", b.s);
    for (const auto& r : b.rungs) out << absl::StrFormat("  %d x %.2f", r.configs, r.budget);
    out << absl::StrFormat("   (%.1f epochs)\n", b.totalBudget());
    cycle += b.totalBudget();
  }
  double total = 0;
  int runs = 0;
  for (int i = 0; i < iterations; ++i) {
    const auto& b = bracketOfIteration(*brackets, i);
    total += b.totalBudget();
    for (const auto& r : b.rungs) runs += r.configs;
  }
  out << absl::StrFormat(
      "one cycle of all brackets: %.1f epochs; %d iterations: %d runs, %.1f epochs\n", cycle,
      iterations, runs, total);
  return out.str();
}

}  // namespace regolith::tuning
