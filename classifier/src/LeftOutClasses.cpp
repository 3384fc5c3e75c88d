// Classes a split leaves without training windows (Training.h: TrainingData::split_classes).
#include <algorithm>

#include "absl/strings/str_cat.h"
#include "regolith/classifier/Training.h"

namespace regolith::classifier {
namespace {

// The rows of `batch` that `keep` accepts (by label), in order, and their refs with them.
template <typename Keep>
WindowBatch rowsWhere(const WindowBatch& batch, Keep keep, std::vector<WindowRef>* refs = nullptr) {
  std::vector<int> rows;
  for (int i = 0; i < batch.count; ++i) {
    if (keep(batch.labels[static_cast<std::size_t>(i)])) rows.push_back(i);
  }
  if (refs) {
    std::vector<WindowRef> kept_refs;
    for (int i : rows) kept_refs.push_back((*refs)[static_cast<std::size_t>(i)]);
    *refs = std::move(kept_refs);
  }
  return selectRows(batch, rows);
}

}  // namespace

std::vector<std::string> TrainingData::leftOutClasses() const {
  std::vector<std::string> out;
  for (const auto& name : split_classes) {
    const auto& kept = dataset.class_names;
    if (std::find(kept.begin(), kept.end(), name) == kept.end()) out.push_back(name);
  }
  return out;
}

int TrainingData::unseenTestWindows(const std::string& name) const {
  const auto k =
      std::find(split_classes.begin(), split_classes.end(), name) - split_classes.begin();
  return static_cast<int>(std::count(unseen_test.labels.begin(), unseen_test.labels.end(), k));
}

absl::Status leaveOutUntrainedClasses(TrainingData& d) {
  const auto& names = d.dataset.class_names;
  const auto counts = classCounts(d.parts.train, names.size());
  std::vector<std::int32_t> renumbered(names.size(), -1);
  std::vector<std::string> kept;
  for (std::size_t k = 0; k < names.size(); ++k) {
    if (counts[k] == 0) continue;
    renumbered[k] = static_cast<std::int32_t>(kept.size());
    kept.push_back(names[k]);
  }
  if (kept.size() == names.size()) return absl::OkStatus();
  if (kept.size() < 2) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the split's training part holds windows of ", kept.size(), " class",
        kept.size() == 1 ? " (" + kept[0] + ")" : "es",
        ": a classifier needs two; choose another --block-seconds, --split-by, --folds, --fold or "
        "--seed"));
  }
  auto& p = d.parts;
  const auto trained = [&](std::int32_t label) {
    return renumbered[static_cast<std::size_t>(label)] >= 0;
  };
  d.unseen_test = rowsWhere(p.test, [&](std::int32_t l) { return !trained(l); });
  p.test = rowsWhere(p.test, trained, &p.test_windows);
  // Validation windows of a class the model lacks would skew its temperature and novelty threshold.
  p.validation = rowsWhere(p.validation, trained, &p.validation_windows);
  for (auto* batch : {&p.train, &p.validation, &p.test}) {
    for (auto& l : batch->labels) l = renumbered[static_cast<std::size_t>(l)];
  }
  d.split_classes = names;
  d.dataset.class_names = std::move(kept);
  return absl::OkStatus();
}

// The left-out classes' test windows scored against the known ones, by the bundle (with its
// novelty model): how well each uncertainty flags terrain the model never saw.
absl::StatusOr<UnseenTerrain> scoreLeftOut(const ModelBundle& bundle, const TrainingData& d,
                                           const Prediction& known) {
  auto novel = bundle.predict(d.unseen_test.data.data(), d.unseen_test.count);
  if (!novel.ok()) return novel.status();
  const Prediction prediction = concatenate(known, *novel);
  std::vector<bool> unseen(static_cast<std::size_t>(known.windows()), false);
  unseen.resize(static_cast<std::size_t>(prediction.windows()), true);
  std::vector<std::string> classes;
  for (const auto& name : d.leftOutClasses()) {
    if (d.unseenTestWindows(name) > 0) classes.push_back(name);
  }
  return scoreUnseen(prediction, unseen, std::move(classes));
}

absl::StatusOr<std::optional<double>> testFalseAlarms(const ModelBundle& bundle,
                                                      Prediction& prediction,
                                                      const WindowBatch& test) {
  if (!bundle.info().novelty || test.count == 0) return std::optional<double>();
  if (auto s = bundle.annotateNovelty(prediction, test.data.data(), test.count); !s.ok()) return s;
  return std::optional<double>(flaggedShare(prediction.novelty_score));
}

}  // namespace regolith::classifier
