#pragma once
// The training pipeline as a library: a dataset spec in, a model bundle (with its provenance)
// out. `regolith train`, `tune` and `fit` are thin front ends over it; a researcher's own C++
// tool can call it the same way.
//
//   TrainingJob job;  job.data = "logs/dataset.yaml";  job.out_dir = "model";
//   auto trained = classifier::trainBundle(job, std::cout);   // progress lines on std::cout

#include <cstdint>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Dataset.h"
#include "regolith/classifier/DatasetLoader.h"
#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/Metrics.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {

struct TrainingJob {
  std::string data;  // dataset spec file, or a folder with dataset.yaml
  std::string root;  // overrides the spec's root when set
  std::string out_dir;
  std::string input_set = "fused";  // stream names ("imu", "imu,joints") or "fused" (all inputs)
  telemetry::WindowSpec windows;
  SplitOptions split;
  ModelSpec model;
  TrainOptions training;
  // The share of validation windows the novelty threshold flags, in (0, 1) (the bundle records it
  // as novelty.false_alarm).
  double novelty_false_alarm = NoveltyModel::kDefaultFalseAlarm;
  // After the epochs, the temperature and the novelty quantiles are chosen on the validation
  // part, train the network again on training + validation the way the run trained it
  // (retrainOptions) and keep the run's temperature and entropy quantiles (what `regolith fit`
  // does to its choice). About twice the training time. `regolith train` turns it on (its
  // default since session 35); off here, so that tune's and fit's study runs stay the networks
  // their validation part judged.
  bool retrain_on_validation = false;
  std::string created_by = "regolith";  // recorded in the bundle's provenance
};

// A dataset loaded and cut into normalised parts for one input set.
struct TrainingData {
  DatasetSpec spec;
  LoadedDataset dataset;
  std::vector<std::string> channels;  // the network's inputs, in order
  PreparedData parts;
  // A split can leave a class without any training window (its only recordings fall in the test
  // or validation part). No model can learn it, so loadTrainingData(job) leaves it out of
  // dataset.class_names and of `parts` (labels renumbered, its validation windows dropped), and
  // keeps its test windows here as unseen terrain, labelled by index into `split_classes` (the
  // classes the split was cut over; empty when none was left out).
  std::vector<std::string> split_classes;
  WindowBatch unseen_test;
  std::vector<std::string> leftOutClasses() const;  // split_classes not in dataset.class_names
  int unseenTestWindows(const std::string& left_out_class) const;
};

// `fixed_channels` / `normalizer`: a bundle's own, to evaluate it on its data contract.
// `only_classes` replaces the spec's class list (a model's classes: the split it was trained on).
absl::StatusOr<TrainingData> loadTrainingData(
    const std::string& data, const std::string& root, const std::string& input_set,
    const std::vector<std::string>* fixed_channels, const telemetry::WindowSpec& windows,
    const SplitOptions& split, const std::optional<Normalizer>& normalizer,
    const std::vector<std::string>* only_classes = nullptr);
// The job's data, split and input set, without the classes the split leaves no training window
// of (TrainingData::split_classes). FailedPrecondition when fewer than two classes remain.
absl::StatusOr<TrainingData> loadTrainingData(const TrainingJob& job);
// What loadTrainingData(job) does after the split; a no-op when every class has training windows.
absl::Status leaveOutUntrainedClasses(TrainingData& data);
// The left-out classes' test windows (data.unseen_test) ranked against the known test windows by
// the bundle's entropy, MI and novelty score; `known` is the bundle's prediction of the known
// test windows (with its novelty scores, testFalseAlarms), so they are scored once. Only for
// data with unseen_test windows.
absl::StatusOr<UnseenTerrain> scoreLeftOut(const ModelBundle& bundle, const TrainingData& data,
                                           const Prediction& known);
// The share of `test`'s windows that the bundle's novelty model flags, scoring `prediction` (of
// those windows, made before the bundle had its novelty model) in place: the false alarms on
// held-out known terrain. Empty without a novelty model or test windows.
absl::StatusOr<std::optional<double>> testFalseAlarms(const ModelBundle& bundle,
                                                      Prediction& prediction,
                                                      const WindowBatch& test);

// Windows per class, indexed by class.
std::vector<int> classCounts(const WindowBatch& batch, std::size_t classes);

// The bundle record of a model trained by `job` on `data`: spec (with its fitted temperature),
// data contract, idle rule and provenance. `created_by` and the time come from the job and now.
BundleInfo describeBundle(const TrainingJob& job, const TrainingData& data, const ModelSpec& spec,
                          const ClassificationMetrics& test, const TrainReport& report);

// A network's view of some windows: each one's predictive entropy [nats] and predicted class,
// what the novelty model's quantiles are read from.
struct WindowsSeen {
  std::vector<double> entropy;
  std::vector<std::int32_t> predicted;
};
absl::StatusOr<WindowsSeen> windowsSeen(const TerrainClassifier& model, const WindowBatch& batch);

// The novelty model of `model`, trained on `train`: the densities fitted on `train`, the
// feature density on `model`'s features, and the entropy and waveform quantiles from
// `seen_validation`, a network's view of `validation` (known terrain that network never trained
// on), so that `false_alarm` of its windows are flagged. `seen_validation` is `model`'s own
// (fitNovelty), or, for a network retrained on training + validation, its run's: then the
// feature density's quantiles come from windows `model` trained on, and are somewhat tight.
// An empty `predicted` (a record older than it) leaves the waveform's quantiles pooled.
absl::StatusOr<NoveltyModel> fitNoveltySeen(const TerrainClassifier& model,
                                            const WindowBatch& train, const WindowBatch& validation,
                                            const WindowsSeen& seen_validation, int classes,
                                            double false_alarm);
// fitNoveltySeen with `model`'s own view of `validation`.
absl::StatusOr<NoveltyModel> fitNovelty(const TerrainClassifier& model, const WindowBatch& train,
                                        const WindowBatch& validation, int classes,
                                        double false_alarm);

// The options that train a network again the way a run trained it, on more windows: each
// member for its own best epoch (`member_best_epochs` when there is one per member of the
// `members`, else every member for `best_epoch`), on the run's learning-rate schedule (its
// epochs, stopped there), with no validation choice of epoch and no temperature fit (the run's
// is kept).
TrainOptions retrainOptions(const TrainOptions& run, int best_epoch,
                            const std::vector<int>& member_best_epochs, int members);

// The run's temperature, which a retrained network without calibration windows keeps.
struct RunTemperature {
  double temperature = 1;
  bool at_lower_bound = false;
};
struct RetrainedNetwork {
  TerrainClassifier model;
  TrainReport report;
};
// A network of `spec` (for `channels` x `window` inputs and `classes`) trained on `train` with
// `options` (retrainOptions of its run; seeded by options.seed). With `calibration` windows
// and options.fit_temperature it fits its own temperature on them; otherwise it keeps `run`'s,
// in the model and its report. What train's retraining on validation and fit's final fit share.
absl::StatusOr<RetrainedNetwork> retrainNetwork(const ModelSpec& spec, int channels, int window,
                                                int classes, const TrainOptions& options,
                                                const WindowBatch& train,
                                                const WindowBatch& calibration,
                                                const RunTemperature& run,
                                                const EpochCallback& on_epoch = {});

struct TrainResult {
  ClassificationMetrics test;           // over the model's classes
  std::vector<WindowOutcome> outcomes;  // per test window of those classes
  TrainReport report;
  std::vector<std::string> class_names;  // the model's
  std::optional<UnseenTerrain> unseen;   // the test windows of classes the split left out
  // Share of the test windows (the trained classes') that the bundle's novelty model flags: its
  // false alarms on held-out data, where validation has TrainingJob::novelty_false_alarm by
  // construction. Empty without a novelty model (no validation part).
  std::optional<double> known_flagged_share;
  std::size_t train_windows = 0, validation_windows = 0, test_windows = 0;
};

// Loads, splits, trains (an epoch line each on `progress`), evaluates on the test part, fits
// the novelty model on validation and saves the bundle to job.out_dir.
absl::StatusOr<TrainResult> trainBundle(const TrainingJob& job, std::ostream& progress);
// The same on data already loaded for the job (an MPI worker's, sent by rank 0).
absl::StatusOr<TrainResult> trainBundle(const TrainingJob& job, const TrainingData& data,
                                        std::ostream& progress);

struct MeanStd {
  double mean = 0, std = 0;
};

// One fold's test figures: over the classes its model was trained on and, apart, the windows of
// classes its training part lacked (with whole recordings held out, a class with one recording).
struct FoldResult {
  ClassificationMetrics test;
  std::vector<WindowOutcome> outcomes;   // per test window (the trained classes'), for pooling
  std::vector<std::string> class_names;  // the fold model's
  std::optional<UnseenTerrain> unseen;
  std::optional<double> known_flagged_share;  // TrainResult's
};

struct CrossValidation {
  SplitBy split_by = SplitBy::kBlocks;
  std::vector<FoldResult> per_fold;
  MeanStd accuracy, f1_weighted, ece_top_label, ece_top_label_floor, auroc_error_entropy,
      auroc_error_mutual_information;
  // The accuracy with every unseen-terrain window counted as an error (what a score over all test
  // windows shows); equal to `accuracy` when no fold left a class out.
  MeanStd accuracy_counting_unseen;
  int unseen_folds = 0;  // folds that left a class out
  // The novelty flag's false alarms on the test parts (FoldResult::known_flagged_share), over
  // the `novelty_folds` folds whose model has a novelty model.
  MeanStd known_flagged_share;
  int novelty_folds = 0;
  // The AUROC means are over the folds whose test part holds errors and correct windows (all
  // folds when none does); a fold with no error has nothing to rank.
  int auroc_folds = 0;
  // Every fold's test windows together, each under its own fold's model (out-of-fold figures, as
  // scikit-learn's cross_val_predict gives them). A fold that left a class out has a lower
  // maximum entropy, so its windows rank slightly differently from the others'.
  PooledMetrics out_of_fold;
};

// Trains one bundle per fold (<out>/fold-K; job.split.folds >= 2) and summarises the test
// metrics; also writes <out>/cv.json (crossValidationJson).
absl::StatusOr<CrossValidation> crossValidate(const TrainingJob& job, std::ostream& progress);
// The folds' test metrics summarised (mean and std), printed and written to <out>/cv.json.
CrossValidation summariseFolds(const TrainingJob& job, std::vector<FoldResult> per_fold,
                               std::ostream& progress);
// The same summary and lines, written nowhere (`regolith eval` on a cross-validation's folder).
// `validation_false_alarm`: the share of validation windows the folds' novelty thresholds flag.
CrossValidation summariseFoldResults(SplitBy split_by, std::vector<FoldResult> per_fold,
                                     double validation_false_alarm, std::ostream& progress);

}  // namespace regolith::classifier
