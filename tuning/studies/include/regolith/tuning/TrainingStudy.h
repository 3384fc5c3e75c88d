#pragma once
// Studies whose objective is training a terrain classifier: the glue between the generic
// BOHB/Hyperband study (Study.h, which knows nothing of networks) and the training pipeline
// (classifier/Training.h). `regolith tune` and `tune --grid` are thin front ends over it.

#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Training.h"
#include "regolith/tuning/SearchSpace.h"
#include "regolith/tuning/Study.h"

namespace regolith::tuning {

class StudyCluster;  // ClusterStudies.h: the runs on an MPI job's worker ranks

// A BOHB / Hyperband / random-search study over the paper's search space for one architecture
// and UQ method.
struct TrainingStudyJob {
  classifier::TrainingJob train;  // data, inputs, windows, split, model (architecture, uq, M)
  StudyOptions study;
  std::string space_yaml;  // optional override of the paper's space
};

// The parameters a space may name (conv_layers, filters_1, dropout, head, ...).
std::vector<std::string> tunableParameters();

// The "front_end" choice for an ensemble of raw members whose last member reads
// raw+spectrogram (ModelSpec::member_front_ends; the head becomes gap, which that member needs).
// For a network that is not an ensemble of two or more, it is plain "raw".
inline constexpr const char* kMixedFrontEnds = "mixed-ensemble";

// The "level_offsets" choices of `regolith fit`'s space: "given", the job's own augmentation
// (the defaults: none), or TrainOptions::augment_offsets "measured" at that
// augment_offset_scale, every member alike. They pay on splits by
// recording and cost splits by blocks (README, "Offsets measured per channel"), so the
// validation part, split like the test part, decides.
inline constexpr const char* kLevelOffsetChoices[] = {"given", "0.25", "0.5", "1"};

// Maps a sampled configuration onto the network and training options; parameters absent from
// the space keep the given values.
void applyConfig(const Config& config, classifier::ModelSpec& spec,
                 classifier::TrainOptions& training);
// One study run's network and training: the configuration applied, round(budget) epochs (at
// least 1, no early stop: the budget is the number of epochs), the run's seed, the caller's
// LibTorch threads.
void configureRun(const Config& config, const RunContext& run, classifier::ModelSpec& spec,
                  classifier::TrainOptions& training);

// Each run trains round(budget) epochs on the training part, one LibTorch thread per worker,
// and reports its best validation cross-entropy as the loss plus test-part metrics. Runs at
// the maximum budget keep their bundle in <out>/bundles/<config>; the best of them is copied
// to <out>/incumbent, ready for the server. Writes <out>/summary.json and returns it.
// With `cluster` (rank 0 of an MPI job) the runs go to the worker ranks; `index` is the
// study's place in the list every rank built (0 for a lone study).
absl::StatusOr<nlohmann::json> runTrainingStudy(const TrainingStudyJob& job, std::ostream& progress,
                                                StudyCluster* cluster = nullptr, int index = 0);

// The studies of a grid file, one per combination of
//   inputs: [imu, fused]            architectures: [cnn, lstm, cnn-lstm]
//   uq: [mc-dropout, flipout]       sequences: [{window: 85, step: 5}, {window: 85, step: 5,
//                                                subsample: 2}]
// (a key left out keeps the base's value), each in <base out>/<inputs>-<uq>-<arch>-w<window>
// -s<step>[-f<subsample>]. Every combination is validated here, before anything trains;
// InvalidArgument names the file and the study.
absl::StatusOr<std::vector<TrainingStudyJob>> gridStudies(const TrainingStudyJob& base,
                                                          const std::string& grid_yaml);
// Runs them, each resumable; returns the folder names of the finished studies. One at a time
// in one process; with `cluster`, as many side by side as there are worker ranks (each
// study's outcome is the same either way), their progress lines prefixed with their names.
absl::StatusOr<std::vector<std::string>> runStudyGrid(const std::vector<TrainingStudyJob>& studies,
                                                      std::ostream& progress,
                                                      StudyCluster* cluster = nullptr);

}  // namespace regolith::tuning
