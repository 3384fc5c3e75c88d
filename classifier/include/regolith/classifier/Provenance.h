#pragma once
// Where a model bundle came from: the tool, the data and its split, the training recipe and
// what the model scored on its test part. Written as `provenance:` in bundle.yaml; bundles
// from before it carry a flat `metrics:` map, read into the same fields.

#include <limits>
#include <map>
#include <optional>
#include <string>
#include <vector>

#include "regolith/classifier/Metrics.h"
#include "regolith/classifier/Split.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {

// The headline figures on the test part, at training time.
struct TestScores {
  int windows = 0;
  double accuracy = 0;
  double f1_weighted = 0;
  double ece_top_label = 0;
  double entropy_mean = 0;      // [nats]
  double mutual_info_mean = 0;  // [nats]
  // Undefined (NaN) where nothing was ranked, as in ClassificationMetrics: a bundle whose
  // provenance predates the figure reads it as unmeasured, not as chance.
  double auroc_error_entropy = std::numeric_limits<double>::quiet_NaN();
  double auroc_error_mutual_information = std::numeric_limits<double>::quiet_NaN();

  static TestScores of(const ClassificationMetrics& m);
};

// What `regolith fit` decided within its budget.
struct FitChoice {
  double budget_s = 0;         // the wall-clock budget given
  bool chose_defaults = true;  // false: the BOHB incumbent won on validation loss
  int study_runs = 0;
};

struct Provenance {
  std::string created_by;   // the tool and its command, e.g. "regolith 0.9 train"
  std::string created_utc;  // ISO 8601, e.g. "2026-12-17T11:20:05Z"
  // The data: the spec (file or folder) as given, the input set, the split.
  std::string dataset;
  std::string input_set;
  SplitOptions split;
  // The classes the split was cut over when the training part lacked some of them (left out of
  // the model); empty: the model's classes.
  std::vector<std::string> split_classes;
  int train_windows = 0, validation_windows = 0, test_windows = 0;
  // The final network trained again on training + the split's validation part (`train`'s
  // default since session 35, `fit`'s final fit): the part's windows are no longer held out.
  // train_windows counts them then; validation_windows is what stayed out of the weights.
  bool retrained_on_validation = false;
  // The recipe (TrainOptions::threads is not recorded: it does not change the model).
  TrainOptions training;
  // The outcome.
  int best_epoch = 0;
  double temperature = 1;
  double train_seconds = 0;
  double train_windows_per_s = 0;
  TestScores test;
  std::optional<FitChoice> fit;

  // The numeric figures as one flat map (test_accuracy, split_seed, train_epochs, ...): what
  // the API's ModelInfo.metrics carries and what bundles before format 2's provenance stored.
  std::map<std::string, double> figures() const;
  // Reads a flat map back; unknown keys are ignored, missing ones keep their defaults.
  static Provenance fromFigures(const std::map<std::string, double>& figures);
};

// The current UTC time as ISO 8601 ("2026-12-17T11:20:05Z"), for created_utc.
std::string utcNow();

}  // namespace regolith::classifier
