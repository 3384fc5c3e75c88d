#include "regolith/classifier/Dataset.h"

#include <algorithm>
#include <cmath>
#include <filesystem>

#include "absl/strings/str_cat.h"

namespace regolith::classifier {
absl::StatusOr<DatasetSpec> resolveDatasetSpec(const std::string& data,
                                               const std::string& root_override) {
  std::error_code ec;
  if (std::filesystem::is_directory(data, ec)) {
    const auto spec = std::filesystem::path(data) / "dataset.yaml";
    if (!std::filesystem::is_regular_file(spec, ec)) {
      return absl::NotFoundError(
          absl::StrCat(data, ": a folder without dataset.yaml; pass a dataset spec file"));
    }
    return DatasetSpec::load(spec.string(), root_override);
  }
  return DatasetSpec::load(data, root_override);
}

absl::StatusOr<PreparedData> prepareDataset(const std::vector<telemetry::Recording>& recordings,
                                            const DatasetOptions& options) {
  if (recordings.empty()) return absl::InvalidArgumentError("no recordings");
  const auto& w = options.windows;
  if (w.window_samples < 1 || w.step_samples < 1 || w.stride < 1) {
    return absl::InvalidArgumentError("window, step and subsample must be >= 1");
  }
  const auto& s = options.split;
  if (s.folds > 1 && (s.fold < 0 || s.fold >= s.folds)) {
    return absl::InvalidArgumentError(
        absl::StrCat("fold ", s.fold, " is not in [0, ", s.folds, ")"));
  }
  if (!(s.block_seconds > 0)) return absl::InvalidArgumentError("block seconds must be > 0");
  std::vector<std::vector<Eigen::Index>> rows;
  for (const auto& rec : recordings) {
    auto r = rec.columnIndices(options.input_channels);
    if (!r.ok()) return r.status();
    rows.push_back(*r);
  }
  // All recordings share one column layout in practice; check it instead of assuming it.
  for (const auto& r : rows) {
    if (r != rows.front()) {
      return absl::InvalidArgumentError("recordings order their channel columns differently");
    }
  }
  const SplitWindows split =
      splitWindows(recordings, options.rate_hz, options.windows, options.split);
  if (split.train.empty() || split.test.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "not enough data for a split: ", split.train.size(), " training and ", split.test.size(),
        " test windows of ", options.windows.window_samples, " samples"));
  }
  PreparedData out;
  out.dropped_mixed = split.dropped_mixed;
  out.train = gatherWindows(recordings, split.train, rows.front(), options.windows);
  out.validation = gatherWindows(recordings, split.validation, rows.front(), options.windows);
  out.test = gatherWindows(recordings, split.test, rows.front(), options.windows);
  out.train_windows = split.train;
  out.validation_windows = split.validation;
  out.test_windows = split.test;
  out.normalizer =
      options.fixed_normalizer ? *options.fixed_normalizer : Normalizer::fit(out.train);
  out.normalizer.apply(out.train);
  out.normalizer.apply(out.validation);
  out.normalizer.apply(out.test);
  return out;
}

}  // namespace regolith::classifier
