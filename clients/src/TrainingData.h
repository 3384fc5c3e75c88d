#pragma once
// The pieces train, tune, eval and fit share (clients-internal): loading a dataset into
// normalised parts, the bundle record of a trained model, and mapping a tuning configuration
// onto a network.

#include <optional>
#include <string>
#include <vector>

#include "regolith/classifier/DatasetLoader.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/tuning/SearchSpace.h"
#include "regolith/tuning/Study.h"

namespace regolith::clients {

// A dataset loaded and cut into normalised parts for one input set.
struct Loaded {
  classifier::DatasetSpec spec;
  classifier::LoadedDataset dataset;
  std::vector<std::string> channels;
  classifier::PreparedData parts;
};

// `fixed_channels` / `normalizer`: a bundle's own, to evaluate it on its data contract.
// `only_classes` replaces the spec's class list (a model's classes: the split it was trained on).
absl::StatusOr<Loaded> loadParts(const std::string& data, const std::string& root,
                                 const std::string& input_set,
                                 const std::vector<std::string>* fixed_channels,
                                 const telemetry::WindowSpec& windows,
                                 const classifier::SplitOptions& split,
                                 const std::optional<classifier::Normalizer>& normalizer,
                                 const std::vector<std::string>* only_classes = nullptr);

std::vector<int> classCounts(const classifier::WindowBatch& b, std::size_t classes);

// What a trained model's bundle says about it: spec, data contract, split and test metrics.
classifier::BundleInfo bundleInfo(const TrainCommand& c, const Loaded& l,
                                  const classifier::ModelSpec& spec,
                                  const classifier::ClassificationMetrics& test,
                                  const classifier::TrainReport& report);

// Maps a sampled configuration onto the network and training options; parameters absent from
// the space keep the command's values.
void applyConfig(const tuning::Config& cfg, classifier::ModelSpec& spec,
                 classifier::TrainOptions& training);
// One study run's network and training: the configuration applied, round(budget) epochs (at
// least 1, no early stop: the budget is the number of epochs), the run's seed, the caller's
// LibTorch threads.
void configureRun(const tuning::Config& cfg, const tuning::RunContext& run,
                  classifier::ModelSpec& spec, classifier::TrainOptions& training);

}  // namespace regolith::clients
