#pragma once
// `regolith fit`: the paper's method as one command, within a wall-clock budget.
//  1. The defaults are trained on the training part: the fallback, and the bar to beat.
//  2. BOHB searches the cnn space (the paper's Table 1 plus the head and the dropout placement)
//     on the same training / validation parts, budgets in epochs up to the defaults' epochs,
//     until what is left of the budget is what the final fit needs. No run sees the test part.
//  3. The better of the incumbent and the defaults by validation loss (same parts, same full
//     budget) is retrained on training + validation for the epochs where its validation loss
//     was lowest. Its temperature and novelty threshold are the ones its train-only run fitted
//     on validation, windows that run never trained on (the retrained model has none left).
//  4. The bundle is scored once on the untouched test part. In <out>: the bundle (bundle.yaml,
//     weights.pt), report.html, fit.json; the study in <out>/study (resumable, as `tune`).

#include <nlohmann/json.hpp>
#include <ostream>
#include <string>

#include "absl/status/statusor.h"
#include "regolith/clients/OfflineTools.h"

namespace regolith::clients {

struct FitCommand {
  TrainCommand train;  // data, inputs, windows, split and seed; model and training: the defaults
  double budget_s = 1200;
  int workers = 1;  // parallel study runs, one LibTorch thread each
};

// "20m", "90s", "1.5h", "1h30m" or plain seconds ("600"); InvalidArgument naming --budget.
absl::StatusOr<double> parseDuration(const std::string& text);

// Returns fit.json's contents (also written to <out>/fit.json).
absl::StatusOr<nlohmann::json> fit(const FitCommand& command, std::ostream& progress);

}  // namespace regolith::clients
