#pragma once
// The paper's method as one call (`regolith fit`), within a wall-clock budget:
//  1. The defaults are trained on the training part: the fallback, and the bar to beat.
//  2. BOHB searches the cnn space (the paper's Table 1 plus the head, the dropout placement,
//     the front end and the measured level offsets: FitChoices.h) on the same training /
//     validation parts, budgets in epochs up to the defaults' epochs, until what is left of the
//     budget is what the final fit needs. No run sees the test part.
//  3. The better of the best full-budget run whose retraining fits the budget (runToRetrain)
//     and the defaults by validation loss (same parts, same epochs) is retrained on training +
//     validation for the epochs where its validation loss was lowest (an ensemble's members
//     each their own), at the learning rates its run had over those epochs (the run's cosine
//     schedule, stopped there). Its temperature and novelty threshold are the ones its
//     train-only run fitted on validation, windows that run never trained on (the retrained
//     model has none left). The retrained network is the more accurate, so that temperature
//     leaves it underconfident; FitJob::hold_out_calibration fits the retrained network's own
//     at the cost of half the validation part's windows (README, "fit's calibration").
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
  // Step 3 retrains on training + half the validation part's split units (finalFitRows) and
  // fits the retrained network's own temperature and novelty threshold on the other half.
  bool hold_out_calibration = false;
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
  // Step 3: what the retrained network trained on and what calibrated it (no window: it has its
  // run's temperature).
  struct Retrained {
    int train_windows = 0, calibration_windows = 0;
    int epochs = 0;                  // its run's best epoch (the members' latest)
    std::vector<int> member_epochs;  // an ensemble's members' own best epochs
    int schedule_epochs = 0;         // its run's epochs
    double temperature = 1;
    bool temperature_at_lower_bound = false;
  } retrained;
};

absl::StatusOr<FitResult> fitBundle(const FitJob& job, std::ostream& progress);

// The study run `fit` retrains: the lowest validation loss below `bar_loss` (the defaults', at
// the same epochs) among the runs at `max_budget` that recorded their best epoch and whose
// retraining fits in `seconds_left` [s] at their own pace: seconds per epoch in the study times
// their best epoch times `parts` (the final fit's training windows over the training part's). None:
// the defaults stay. Shorter runs are not candidates: retrained for a best epoch early in a short
// schedule, with that run's temperature, one read ECE 0.130 where the defaults read 0.038 (README,
// fit's budget).
std::optional<std::size_t> runToRetrain(const std::vector<RunRecord>& runs, double max_budget,
                                        double bar_loss, double parts, double seconds_left);

// The validation part's windows (row indices) split for the final fit: `training` ones join the
// training part, `calibration` ones fit the retrained network's own temperature and novelty
// threshold, on windows it never trained on. Split by split units (WindowBatch::units; the
// recordings, else each window, when unknown) so that no unit's overlapping windows fall on
// both sides: each class's units in order of first appearance, dealt alternately, the first to
// calibration (a class with a single validation unit calibrates and does not train).
struct FinalFitRows {
  std::vector<int> training, calibration;
};
FinalFitRows finalFitRows(const classifier::WindowBatch& validation);

}  // namespace regolith::tuning
