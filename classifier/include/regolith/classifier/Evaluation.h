#pragma once
// Evaluating a saved bundle on a dataset: the split it was trained with re-created (same seed
// and block length), one of its parts predicted (the test part unless asked otherwise), metrics
// over the model's own classes and, when the dataset holds classes the model never saw, how well
// its uncertainty flags them.

#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Metrics.h"
#include "regolith/classifier/Split.h"
#include "regolith/classifier/Uncertainty.h"

namespace regolith::classifier {

struct WindowOrigin {
  std::string recording;                  // the recording's name
  std::int64_t start_ns = 0, end_ns = 0;  // first and last sample of the window's span
};

// A dataset may hold classes the model was never trained on: their test windows are unseen
// terrain, scored apart (how well entropy, MI and the novelty score tell them from known
// terrain); the metrics cover the windows of the model's own classes.
struct UnseenTerrain {
  std::vector<std::string> classes;  // the dataset's classes the model does not know
  int windows = 0;
  double auroc_entropy = 0.5, auroc_mutual_information = 0.5;  // unseen vs known windows
  std::optional<double> auroc_novelty;                         // with the bundle's novelty model
  std::optional<double> flagged_share;                         // of unseen windows flagged novel
};

// How well entropy, MI and (when the prediction carries them) novelty scores rank the windows
// flagged in `unseen` above the others; `classes` names the unseen ones.
UnseenTerrain scoreUnseen(const Prediction& prediction, const std::vector<bool>& unseen,
                          std::vector<std::string> classes);

// Share of the windows that a prediction's novelty scores flag novel (isNovel); the second form
// counts only the rows with among[k] == value. 0 for no rows.
double flaggedShare(const Eigen::VectorXf& novelty_score);
double flaggedShare(const Eigen::VectorXf& novelty_score, const std::vector<bool>& among,
                    bool value);

// Predictions with their true labels (the model's class indices), for reports.
struct EvaluatedWindows {
  Prediction prediction;
  std::vector<std::int32_t> labels;
};

struct EvalOptions {
  SplitPart part = SplitPart::kTest;  // the others: e.g. a reference set for one's own detector
  std::string inference_precision;    // "fp32", "int16", "bf16"; empty: the bundle's own
  bool vectors = false;               // also each window's features and terrain signature
  // Also the windows of classes the model never trained on from the split's other parts, where
  // they come from a log (Recording::source) that gave the model no training window: with whole
  // recordings held out, a class with one recording has no test windows, and an unseen window
  // from a trained log would share its drive (sensor biases, conditions) with training. The
  // known classes' windows still come from `part` alone.
  bool unseen_from_untrained_logs = false;
  // Flag this share of validation windows instead of the bundle's own (0: the bundle's), from
  // the quantiles the bundle keeps (ModelBundle::setNoveltyFalseAlarm): another operating point
  // without retraining. A bundle written before session 27 has no such quantiles; they are then
  // recomputed from the model's validation part (EvalResult::novelty_quantiles_recomputed_from).
  double novelty_false_alarm = 0;
};

struct EvalResult {
  SplitPart part = SplitPart::kTest;  // the part predicted
  // The network's weights trained on (some of) the part's windows: the training part, or the
  // validation part of a bundle retrained on it (Provenance::retrained_on_validation). Its
  // figures are then no held-out estimate.
  bool part_trained_on = false;
  ClassificationMetrics metrics;         // over the windows of known terrain
  std::vector<std::string> class_names;  // the bundle's
  EvaluatedWindows windows;              // the known-terrain windows
  // Every test window, in one order: its prediction, true class (by the dataset's name) and
  // where it comes from.
  Prediction all;
  std::vector<std::string> labels;
  std::vector<WindowOrigin> origins;
  std::optional<UnseenTerrain> unseen;  // when the dataset has classes the model lacks
  // With a novelty model: the share of known-terrain windows flagged novel, the false alarms.
  // The threshold flags novelty_false_alarm of validation windows; new drives can see more.
  std::optional<double> known_flagged_share;
  // With a novelty model: the share of validation windows its threshold flags (the bundle's, or
  // EvalOptions::novelty_false_alarm).
  std::optional<double> novelty_false_alarm;
  // How many validation windows the novelty statistic's quantiles were recomputed from, for a
  // bundle that predates them (EvalOptions::novelty_false_alarm); 0 when the bundle kept them.
  int novelty_quantiles_recomputed_from = 0;
  // With EvalOptions::vectors, per window in `all`'s order: what the classifier's head sees (the
  // first member's features, TerrainClassifier::features) and the window's terrain signature
  // (windowSignature, its columns named in `signature_names`), both of normalised windows.
  FeatureMatrix features;
  FeatureMatrix signatures;
  std::vector<std::string> signature_names;
  std::string
      inference_precision;  // the arithmetic the predictions ran in ("fp32", "int16", "bf16")
};

// A model whose split left classes out (Provenance::split_classes) is evaluated on that split,
// re-created over the same classes, and the left-out classes' windows of the same part are unseen
// terrain. FailedPrecondition when the dataset lacks one of the model's (or its split's) classes,
// or its rate or channels do not match the bundle's. `options.inference_precision` runs the bundle
// in another arithmetic than its own, to check one against the other on a user's logs;
// InvalidArgument for another name.
absl::StatusOr<EvalResult> evaluateBundle(const std::string& model_dir, const std::string& data,
                                          const std::string& root, const SplitOptions& split,
                                          const EvalOptions& options = {});

}  // namespace regolith::classifier
