#pragma once
// From a directory of labelled-csv recordings to normalised train / validation / test batches.

#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/DatasetSpec.h"
#include "regolith/classifier/Normalizer.h"
#include "regolith/classifier/Split.h"

namespace regolith::classifier {

struct DatasetOptions {
  std::vector<std::string> class_names;
  std::vector<std::string> input_channels;
  double rate_hz = 100.0;
  telemetry::WindowSpec windows;
  SplitOptions split;
  // Normalise with these statistics (a trained bundle's) instead of fitting them on `train`.
  std::optional<Normalizer> fixed_normalizer;
};

struct PreparedData {
  WindowBatch train, validation, test;  // normalised with `normalizer`
  // Where each window comes from, in batch order.
  std::vector<WindowRef> train_windows, validation_windows, test_windows;
  Normalizer normalizer;  // fitted on `train` only (or the fixed one)
  std::size_t dropped_mixed = 0;
};

// The spec behind `--data`: a spec file, or a folder holding a `dataset.yaml` (as the
// simulator writes beside its logs). NotFound when neither.
absl::StatusOr<DatasetSpec> resolveDatasetSpec(const std::string& data,
                                               const std::string& root_override = "");

absl::StatusOr<PreparedData> prepareDataset(const std::vector<telemetry::Recording>& recordings,
                                            const DatasetOptions& options);

}  // namespace regolith::classifier
