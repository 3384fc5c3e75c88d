#pragma once
// The paper's method as one call (`regolith fit`), within a wall-clock budget:
//  1. The defaults are trained on the training part: the fallback, and the bar to beat.
//  2. BOHB searches the cnn space (the paper's Table 1 plus the head, the dropout placement,
//     the front end and the measured level offsets: FitChoices.h) on the same training /
//     validation parts, budgets in epochs up to the defaults' epochs, until what is left of the
//     budget is what the final fit needs. No run sees the test part.
//  3. The better of the best full-budget run whose retraining fits the budget (runToRetrain)
//     and the defaults by validation loss (same parts, same epochs) is retrained on training +
//     validation for the epochs where its validation loss was lowest, at the learning rates its
//     run had over those epochs (the run's cosine schedule, stopped there). Its temperature and
//     novelty threshold are the ones its train-only run fitted on validation, windows that run
//     never trained on (the retrained model has none left).
//  4. The bundle is scored once on the untouched test part. In <out>: the bundle (bundle.yaml
//     with FitChoice in its provenance, weights.pt) and fit.json; the study in <out>/study
//     (resumable, as a tune study).

#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/Training.h"
#include "regolith/tuning/Study.h"

namespace regolith::tuning {

struct FitJob {
  classifier::TrainingJob
      train;               // data, inputs, windows, split, seed; model and training: the defaults
  double budget_s = 1200;  // wall clock [s]
  int workers = 1;         // parallel study runs, one LibTorch thread each
};

struct FitResult {
  nlohmann::json summary;  // fit.json's contents
  bool chose_defaults = true;
  std::vector<std::string> class_names;
  classifier::ClassificationMetrics test;
  classifier::EvaluatedWindows test_windows;  // the test part, for a report
  // The test windows of classes the split left without training windows (`--folds`), scored
  // as unseen terrain by the bundle; none when every class trained.
  std::optional<classifier::UnseenTerrain> unseen;
  // The share of the test part's windows that the bundle's novelty model flags (its false
  // alarms; classifier::TrainResult's); none without a novelty model.
  std::optional<double> known_flagged_share;
};

absl::StatusOr<FitResult> fitBundle(const FitJob& job, std::ostream& progress);

// The study run `fit` retrains: the lowest validation loss below `bar_loss` (the defaults', at
// the same epochs) among the runs at `max_budget` that kept what the final fit needs
// (temperature, validation entropies) and whose retraining fits in `seconds_left` [s] at their
// own pace: seconds per epoch in the study times their best epoch times `parts` (training +
// validation windows over training's). None: the defaults stay. Shorter runs are not
// candidates: retrained for a best epoch early in a short schedule, with that run's
// temperature, one read ECE 0.130 where the defaults read 0.038 (README, fit's budget).
std::optional<std::size_t> runToRetrain(const std::vector<RunRecord>& runs, double max_budget,
                                        double bar_loss, double parts, double seconds_left);

}  // namespace regolith::tuning
