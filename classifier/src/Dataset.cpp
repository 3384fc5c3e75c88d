#include "regolith/classifier/Dataset.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include <filesystem>

namespace regolith::classifier {
absl::StatusOr<DatasetSpec> resolveDatasetSpec(const std::string& data, const std::string& root_override) {
  std::error_code ec;
  if (std::filesystem::is_directory(data, ec)) {
    const auto spec = std::filesystem::path(data) / "dataset.yaml";
    if (!std::filesystem::is_regular_file(spec, ec)) {
      return absl::NotFoundError(absl::StrCat(data, ": a folder without dataset.yaml; pass a dataset spec file"));
    }
    return DatasetSpec::load(spec.string(), root_override);
  }
  return DatasetSpec::load(data, root_override);
}

absl::StatusOr<PreparedData> prepareDataset(const std::vector<Recording>& recordings,
                                            const DatasetOptions& options) {
  if (recordings.empty()) return absl::InvalidArgumentError("no recordings");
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
      splitByBlocks(recordings, options.rate_hz, options.windows, options.split);
  if (split.train.empty() || split.test.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "not enough data for a split: ", split.train.size(), " training and ", split.test.size(),
        " test windows of ", options.windows.window_samples, " samples"));
  }
  PreparedData out;
  out.dropped_mixed = split.dropped_mixed;
  const int w = options.windows.window_samples;
  out.train = gatherWindows(recordings, split.train, rows.front(), w);
  out.validation = gatherWindows(recordings, split.validation, rows.front(), w);
  out.test = gatherWindows(recordings, split.test, rows.front(), w);
  out.normalizer =
      options.fixed_normalizer ? *options.fixed_normalizer : Normalizer::fit(out.train);
  out.normalizer.apply(out.train);
  out.normalizer.apply(out.validation);
  out.normalizer.apply(out.test);
  return out;
}

}  // namespace regolith::classifier
