#pragma once
// The offline halves of the CLI: simulate logs, train and evaluate model bundles.

#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Dataset.h"
#include "regolith/classifier/Metrics.h"
#include "regolith/classifier/TerrainClassifier.h"
#include "regolith/clients/EvalReport.h"
#include "regolith/sim/Rover.h"
#include "regolith/sim/Site.h"
#include "regolith/tuning/Study.h"

namespace regolith::clients {

struct SimulateOptions {
  std::string out_dir;
  int traverses = 6;
  int waypoints_per_traverse = 4;
  std::string prefix = "traverse";
  sim::SiteOptions site;
  sim::RoverOptions rover;
};

struct SimulateResult {
  std::vector<std::string> logs;  // labelled-csv files
  std::string ground_truth;       // GeoTIFF
  std::string tracks;             // GeoJSON of the driven tracks
  std::vector<std::string> class_names;
  std::size_t samples = 0;
};

// Writes <out>/site.tif (ground truth), <out>/tracks.geojson (driven tracks, longitude and
// latitude on the site's body), <out>/logs/<prefix>_NN.csv and <out>/logs/dataset.yaml.
absl::StatusOr<SimulateResult> simulate(const SimulateOptions& options, std::ostream& progress);

struct TrainCommand {
  std::string data;  // dataset spec file, or a folder with dataset.yaml
  std::string root;  // overrides the spec's root when set
  std::string out_dir;
  std::string input_set = "fused";  // stream names ("imu", "imu,joints") or "fused" (all inputs)
  telemetry::WindowSpec windows;
  classifier::SplitOptions split;
  classifier::ModelSpec model;
  classifier::TrainOptions training;
};

struct TrainResult {
  classifier::ClassificationMetrics test;
  classifier::TrainReport report;
  std::vector<std::string> class_names;
  std::size_t train_windows = 0, validation_windows = 0, test_windows = 0;
};

// Loads, splits, trains, evaluates on the test part and saves the bundle (with its metrics).
absl::StatusOr<TrainResult> train(const TrainCommand& command, std::ostream& progress);

// Trains one bundle per fold (<out>/fold-K) and reports mean ± std of the test metrics; also
// writes <out>/cv.json.
absl::StatusOr<nlohmann::json> crossValidate(const TrainCommand& command, std::ostream& progress);

// A BOHB / Hyperband / random-search study over the paper's search space for one architecture
// and UQ method. Each run trains round(budget) epochs (at least 1) on the training part, one
// LibTorch thread per worker, and reports its best validation cross-entropy as the loss plus
// test-part metrics. Runs at the maximum budget keep their bundle in <out>/bundles/<config>;
// the best of them is copied to <out>/incumbent, ready for the server. Writes
// <out>/summary.json and returns it.
struct TuneCommand {
  TrainCommand train;  // data, inputs, windows, split, model (architecture, uq, M), seed
  tuning::StudyOptions study;
  std::string space_yaml;  // optional override of the paper's space
};
std::vector<std::string> tunableParameters();
absl::StatusOr<nlohmann::json> tune(const TuneCommand& command, std::ostream& progress);
// The paper's study grid, or any subset: one study per combination of the grid file's
//   inputs: [imu, fused]            architectures: [cnn, lstm, cnn-lstm]
//   uq: [mc-dropout, flipout]       sequences: [{window: 85, step: 5}, {window: 85, step: 5,
//   subsample: 2}]
// into <out>/<inputs>-<uq>-<arch>-w<window>-s<step>[-f<subsample>], each resumable; then
// <out>/report.html and report.json over all candidates. Every combination is validated before
// the first one trains.
absl::StatusOr<nlohmann::json> tuneGrid(const TuneCommand& base, const std::string& grid_yaml,
                                        std::ostream& progress);

// The brackets a study will run (configs and budget per rung, total epochs), for sizing it.
absl::StatusOr<std::string> scheduleText(double min_budget, double max_budget, double eta,
                                         int iterations);

// Re-creates the split the bundle was trained with (same seed and block length) and
// evaluates the bundle on the test part of the dataset. FailedPrecondition when the dataset's
// classes, rate or channels do not match the bundle.
struct WindowOrigin {
  std::string recording;              // the recording's name
  std::int64_t start_ns = 0, end_ns = 0;  // first and last sample of the window's span
};

// A dataset may hold classes the model was never trained on: their test windows are unseen
// terrain, scored apart (how well entropy, MI and the novelty score tell them from known
// terrain); the metrics cover the windows of the model's own classes.
struct UnseenTerrain {
  std::vector<std::string> classes;  // the dataset's classes the model does not know
  int windows = 0;
  double auroc_entropy = 0.5, auroc_mutual_information = 0.5;  // unseen vs known windows
  std::optional<double> auroc_novelty;  // with the bundle's novelty model
  std::optional<double> flagged_share;  // of unseen windows flagged novel
};

struct EvalResult {
  classifier::ClassificationMetrics metrics;  // over the windows of known terrain
  std::vector<std::string> class_names;       // the bundle's
  EvaluatedWindows windows;                   // the known-terrain windows, for reports
  // Every test window, in one order: its prediction, true class (by the dataset's name) and
  // where it comes from.
  classifier::Prediction all;
  std::vector<std::string> labels;
  std::vector<WindowOrigin> origins;
  std::optional<UnseenTerrain> unseen;           // when the dataset has classes the model lacks
};
nlohmann::json unseenJson(const UnseenTerrain& unseen);

absl::StatusOr<EvalResult> evaluate(const std::string& model_dir, const std::string& data,
                                    const std::string& root, const classifier::SplitOptions& split);

// What a dataset spec yields: recordings, rates, class balance, idle trimmed, windows per part.
absl::StatusOr<nlohmann::json> summariseDataset(const std::string& data, const std::string& root,
                                                const telemetry::WindowSpec& windows,
                                                const classifier::SplitOptions& split,
                                                std::ostream& out);

nlohmann::json metricsJson(const classifier::ClassificationMetrics& m,
                           const std::vector<std::string>& classes);
void printMetrics(std::ostream& out, const classifier::ClassificationMetrics& m,
                  const std::vector<std::string>& classes);

}  // namespace regolith::clients
