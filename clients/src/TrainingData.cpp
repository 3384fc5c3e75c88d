#include "TrainingData.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"

namespace regolith::clients {

absl::StatusOr<Loaded> loadParts(const std::string& data, const std::string& root,
                                 const std::string& input_set,
                                 const std::vector<std::string>* fixed_channels,
                                 const telemetry::WindowSpec& windows,
                                 const classifier::SplitOptions& split,
                                 const std::optional<classifier::Normalizer>& normalizer,
                                 const std::vector<std::string>* only_classes) {
  Loaded l;
  auto spec = classifier::resolveDatasetSpec(data, root);
  if (!spec.ok()) return spec.status();
  l.spec = std::move(*spec);
  if (only_classes) l.spec.classes = *only_classes;
  auto dataset = classifier::loadDataset(l.spec);
  if (!dataset.ok()) return dataset.status();
  l.dataset = std::move(*dataset);
  if (fixed_channels) {
    l.channels = *fixed_channels;
  } else {
    auto channels = l.spec.inputChannels(input_set);
    if (!channels.ok()) return channels.status();
    l.channels = std::move(*channels);
  }
  classifier::DatasetOptions d;
  d.class_names = l.dataset.class_names;
  d.input_channels = l.channels;
  d.rate_hz = l.spec.rate_hz;
  d.windows = windows;
  d.split = split;
  d.fixed_normalizer = normalizer;
  auto parts = classifier::prepareDataset(l.dataset.recordings, d);
  if (!parts.ok()) return parts.status();
  l.parts = std::move(*parts);
  return l;
}

std::vector<int> classCounts(const classifier::WindowBatch& b, std::size_t classes) {
  std::vector<int> counts(classes, 0);
  for (auto label : b.labels) ++counts[static_cast<std::size_t>(label)];
  return counts;
}

// What a trained model's bundle says about it: spec, data contract, split and test metrics.
classifier::BundleInfo bundleInfo(const TrainCommand& c, const Loaded& l,
                                  const classifier::ModelSpec& spec,
                                  const classifier::ClassificationMetrics& test,
                                  const classifier::TrainReport& report) {
  classifier::BundleInfo info;
  info.model_id = absl::StrCat(spec.architecture, "-", spec.uq_method, "-", c.input_set, "-w",
                               c.windows.window_samples, "-s", c.training.seed);
  info.spec = spec;  // with the fitted temperature
  info.class_names = l.dataset.class_names;
  info.input_channels = l.channels;
  info.sample_rate_hz = l.spec.rate_hz;
  info.windows = c.windows;
  info.normalizer = l.parts.normalizer;
  // The standstill rule travels with the model when the network reads its speed channels.
  const auto& speeds = l.spec.idle.speed_channels;
  if (std::all_of(speeds.begin(), speeds.end(), [&](const std::string& s) {
        return std::find(l.channels.begin(), l.channels.end(), s) != l.channels.end();
      })) {
    info.idle = l.spec.idle;
  }
  info.metrics = {{"test_accuracy", test.accuracy},
                  {"test_f1_weighted", test.f1_weighted},
                  {"test_ece_top_label", test.ece_top_label},
                  {"test_entropy_mean", test.entropy_mean},
                  {"test_windows", static_cast<double>(test.windows)},
                  {"best_epoch", static_cast<double>(report.best_epoch)},
                  {"temperature", report.temperature},
                  {"train_windows_per_s", report.windows_per_second},
                  {"split_seed", static_cast<double>(c.split.seed)},
                  {"split_by_recording", c.split.by == classifier::SplitBy::kRecording ? 1.0 : 0.0},
                  {"split_folds", static_cast<double>(c.split.folds)},
                  {"split_fold", static_cast<double>(c.split.fold)},
                  {"split_block_seconds", c.split.block_seconds},
                  {"train_learning_rate", c.training.learning_rate},
                  {"train_cosine_lr", c.training.cosine_schedule ? 1.0 : 0.0},
                  {"train_epochs", static_cast<double>(c.training.epochs)},
                  {"train_batch_size", static_cast<double>(c.training.batch_size)}};
  return info;
}


// Maps a sampled configuration onto the network and training options; parameters absent from
// the space keep the command's values.
void applyConfig(const tuning::Config& cfg, classifier::ModelSpec& spec,
                 classifier::TrainOptions& training) {
  const auto layerCount = [&](const char* name, std::size_t current) {
    return static_cast<std::size_t>(
        cfg.number(name, cfg.number("layers", static_cast<double>(current))));
  };
  const auto perLayer = [&](std::vector<int>& values, std::size_t layers, const char* base) {
    values.resize(layers, values.empty() ? 16 : values.back());
    for (std::size_t k = 0; k < layers; ++k) {
      values[k] = static_cast<int>(cfg.number(absl::StrCat(base, k + 1), values[k]));
    }
  };
  if (spec.architecture == "cnn" || spec.architecture == "cnn-lstm") {
    const auto layers = layerCount("conv_layers", spec.filters.size());
    perLayer(spec.filters, layers, "filters_");
    perLayer(spec.kernels, layers, "kernel_");
  }
  if (spec.architecture == "lstm" || spec.architecture == "cnn-lstm") {
    perLayer(spec.lstm_units, layerCount("lstm_layers", spec.lstm_units.size()), "lstm_units_");
  }
  spec.pool = static_cast<int>(cfg.number("pool", spec.pool));
  spec.dropout = static_cast<float>(cfg.number("dropout", spec.dropout));
  spec.head = cfg.category("head", spec.head);
  spec.dropout_at = cfg.category("dropout_at", spec.dropout_at);
  training.batch_size = static_cast<int>(cfg.number("batch_size", training.batch_size));
  training.learning_rate = cfg.number("learning_rate", training.learning_rate);
}

void configureRun(const tuning::Config& cfg, const tuning::RunContext& run,
                  classifier::ModelSpec& spec, classifier::TrainOptions& training) {
  applyConfig(cfg, spec, training);
  training.epochs = std::max(1, static_cast<int>(std::lround(run.budget)));
  training.patience = training.epochs;
  training.seed = run.seed;
  training.threads = 0;
}

}  // namespace regolith::clients
