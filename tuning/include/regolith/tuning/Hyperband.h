#pragma once
// Hyperband's brackets exactly as HpBandSter computes them:
//   S = floor(log_eta(max / min)) + 1 brackets; iteration i runs bracket s = S - 1 - (i mod S);
//   n0 = floor(floor(S / (s + 1)) * eta^s) configs, n_k = max(floor(n0 * eta^-k), 1) in rung k,
//   at budgets max * eta^-(s - k).
// (min 1, max 50, eta 3) gives [27, 9, 3, 1], [9, 3, 1], [6, 2], [4] at 1.85 / 5.56 / 16.67 / 50.

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::tuning {

struct Rung {
  int configs = 0;
  double budget = 0;  // epochs
};

struct Bracket {
  int s = 0;
  std::vector<Rung> rungs;
  double totalBudget() const;  // sum over rungs of configs x budget
};

// InvalidArgument for min <= 0, max < min or eta <= 1.
absl::StatusOr<std::vector<Bracket>> hyperbandBrackets(double min_budget, double max_budget,
                                                       double eta);
// The bracket of iteration `i` (0-based).
const Bracket& bracketOfIteration(const std::vector<Bracket>& brackets, int iteration);

// The brackets a study will run (configs and budget per rung, epochs per bracket, one cycle's
// total and `iterations`' total), as text for sizing it before it runs.
absl::StatusOr<std::string> describeSchedule(double min_budget, double max_budget, double eta,
                                             int iterations);

}  // namespace regolith::tuning
