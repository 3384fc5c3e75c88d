#include "regolith/classifier/Dataset.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "regolith/classifier/LabelledCsv.h"

namespace regolith::classifier {
namespace {

double medianRateHz(const Recording& rec) {
  std::vector<Timestamp> dt;
  for (std::size_t i = 1; i < rec.time_ns.size(); ++i)
    dt.push_back(rec.time_ns[i] - rec.time_ns[i - 1]);
  if (dt.empty()) return 0;
  std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
  return 1e9 / static_cast<double>(dt[dt.size() / 2]);
}

}  // namespace

absl::StatusOr<std::vector<Recording>> loadLabelledDirectory(
    const std::string& directory, const std::vector<std::string>& class_names, double rate_hz) {
  auto files = listCsvFiles(directory);
  if (!files.ok()) return files.status();
  if (files->empty()) return absl::NotFoundError(absl::StrCat(directory, ": no *.csv recordings"));
  std::vector<Recording> recordings;
  for (const auto& f : *files) {
    auto rec = readLabelledCsv(f, class_names);
    if (!rec.ok()) return rec.status();
    if (rec->labels.empty()) {
      return absl::InvalidArgumentError(absl::StrCat(f, ": no '", kLabelColumn, "' column"));
    }
    const double found = medianRateHz(*rec);
    if (std::abs(found - rate_hz) > 0.05 * rate_hz) {
      return absl::FailedPreconditionError(absl::StrCat(
          f, ": sample rate ", found, " Hz differs from the expected ", rate_hz, " Hz"));
    }
    recordings.push_back(std::move(*rec));
  }
  return recordings;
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
