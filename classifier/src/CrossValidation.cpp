#include <cmath>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/classifier/Training.h"

// Cross-validation over the training pipeline (Training.h): a bundle per fold, the folds'
// figures summarised.
namespace regolith::classifier {
namespace fs = std::filesystem;
namespace {

MeanStd meanStd(const std::vector<double>& values) {
  MeanStd out;
  if (values.empty()) return out;
  for (double v : values) out.mean += v;
  out.mean /= static_cast<double>(values.size());
  for (double v : values) out.std += (v - out.mean) * (v - out.mean);
  out.std = std::sqrt(out.std / static_cast<double>(values.size()));
  return out;
}

template <typename Figure>
MeanStd meanStd(const std::vector<FoldResult>& folds, Figure figure) {
  std::vector<double> values;
  for (const auto& f : folds) values.push_back(figure(f));
  return meanStd(values);
}

MeanStd meanStd(const std::vector<FoldResult>& folds, double ClassificationMetrics::*figure) {
  return meanStd(folds, [figure](const FoldResult& f) { return f.test.*figure; });
}

// AUROC(uncertainty -> error) ranks a fold's errors against its correct windows; a fold with
// no error (or nothing right) has none to rank, and Metrics scores it NaN. The folds that
// have both are the ones an AUROC mean can use.
std::vector<FoldResult> foldsWithErrorsToRank(const std::vector<FoldResult>& folds) {
  std::vector<FoldResult> out;
  for (const auto& f : folds) {
    if (f.test.accuracy > 0 && f.test.accuracy < 1) out.push_back(f);
  }
  return out;
}

// The out-of-fold figures, and a line for them; nothing when no fold kept its outcomes.
PooledMetrics poolFolds(const std::vector<FoldResult>& folds, std::ostream& progress) {
  std::vector<WindowOutcome> all;
  for (const auto& f : folds) all.insert(all.end(), f.outcomes.begin(), f.outcomes.end());
  if (all.empty()) return {};
  const PooledMetrics m = pooledMetrics(all);
  progress << absl::StrFormat(
      "  out of fold (all %d windows, each under its fold's model): accuracy %.3f, ECE %.3f "
      "(a calibrated model's: %.3f), NLL %.3f, AUROC(entropy -> error) %s, AUROC(MI -> error) "
      "%s\n",
      m.windows, m.accuracy, m.ece_top_label, m.ece_top_label_floor, m.nll,
      aurocText(m.auroc_error_entropy), aurocText(m.auroc_error_mutual_information));
  return m;
}

}  // namespace

absl::StatusOr<CrossValidation> crossValidate(const TrainingJob& job, std::ostream& progress) {
  if (job.split.folds < 2) return absl::InvalidArgumentError("cross-validation needs --folds >= 2");
  std::vector<FoldResult> per_fold;
  for (int k = 0; k < job.split.folds; ++k) {
    progress << absl::StrFormat("fold %d/%d (%s split)\n", k + 1, job.split.folds,
                                splitByName(job.split.by));
    TrainingJob fold = job;
    fold.split.fold = k;
    fold.out_dir = (fs::path(job.out_dir) / absl::StrCat("fold-", k)).string();
    auto r = trainBundle(fold, progress);
    if (!r.ok()) return r.status();
    printMetrics(progress, r->test, r->class_names);
    if (r->known_flagged_share) printKnownFlagged(progress, *r->known_flagged_share);
    if (r->unseen) printUnseen(progress, *r->unseen);
    per_fold.push_back(
        {r->test, std::move(r->outcomes), r->class_names, r->unseen, r->known_flagged_share});
  }
  return summariseFolds(job, std::move(per_fold), progress);
}

CrossValidation summariseFolds(const TrainingJob& job, std::vector<FoldResult> per_fold,
                               std::ostream& progress) {
  CrossValidation cv =
      summariseFoldResults(job.split.by, std::move(per_fold), job.novelty_false_alarm, progress);
  std::ofstream(fs::path(job.out_dir) / "cv.json") << crossValidationJson(cv).dump(2) << "\n";
  return cv;
}

CrossValidation summariseFoldResults(SplitBy split_by, std::vector<FoldResult> per_fold,
                                     double validation_false_alarm, std::ostream& progress) {
  CrossValidation cv;
  cv.split_by = split_by;
  cv.per_fold = std::move(per_fold);
  using M = ClassificationMetrics;
  cv.accuracy = meanStd(cv.per_fold, &M::accuracy);
  cv.f1_weighted = meanStd(cv.per_fold, &M::f1_weighted);
  cv.ece_top_label = meanStd(cv.per_fold, &M::ece_top_label);
  cv.ece_top_label_floor = meanStd(cv.per_fold, &M::ece_top_label_floor);
  const auto ranked = foldsWithErrorsToRank(cv.per_fold);
  cv.auroc_folds = static_cast<int>(ranked.size());
  // Every fold's AUROC is NaN when none has errors to rank, and so is their mean.
  const auto& auroc_folds = ranked.empty() ? cv.per_fold : ranked;
  cv.auroc_error_entropy = meanStd(auroc_folds, &M::auroc_error_entropy);
  cv.auroc_error_mutual_information = meanStd(auroc_folds, &M::auroc_error_mutual_information);
  const auto aurocMeanText = [](const MeanStd& a) {
    return std::isnan(a.mean) ? aurocText(a.mean) : absl::StrFormat("%.3f ± %.3f", a.mean, a.std);
  };
  progress << absl::StrFormat(
      "cross-validation over %d folds (%s): accuracy %.3f ± %.3f, weighted F1 %.3f ± %.3f, ECE "
      "%.3f ± %.3f (a calibrated model's: %.3f), AUROC(entropy -> error) %s, AUROC(MI -> error) "
      "%s (over the %d folds with errors to rank)\n",
      static_cast<int>(cv.per_fold.size()), splitByName(split_by), cv.accuracy.mean,
      cv.accuracy.std, cv.f1_weighted.mean, cv.f1_weighted.std, cv.ece_top_label.mean,
      cv.ece_top_label.std, cv.ece_top_label_floor.mean, aurocMeanText(cv.auroc_error_entropy),
      aurocMeanText(cv.auroc_error_mutual_information), cv.auroc_folds);
  std::vector<double> false_alarms;
  for (const auto& f : cv.per_fold) {
    if (f.known_flagged_share) false_alarms.push_back(*f.known_flagged_share);
  }
  cv.novelty_folds = static_cast<int>(false_alarms.size());
  cv.known_flagged_share = meanStd(false_alarms);
  if (cv.novelty_folds > 0) {
    progress << absl::StrFormat(
        "  novelty flag on the test parts: %.1f ± %.1f %% of known-terrain windows over %d folds "
        "(false alarms; %g %% of validation by construction)\n",
        100.0 * cv.known_flagged_share.mean, 100.0 * cv.known_flagged_share.std, cv.novelty_folds,
        100.0 * validation_false_alarm);
  }
  cv.accuracy_counting_unseen = meanStd(cv.per_fold, [](const FoldResult& f) {
    const double unseen = f.unseen ? f.unseen->windows : 0;
    return f.test.accuracy * f.test.windows / (f.test.windows + unseen);
  });
  for (std::size_t k = 0; k < cv.per_fold.size(); ++k) {
    const auto& u = cv.per_fold[k].unseen;
    if (!u) continue;
    ++cv.unseen_folds;
    progress << absl::StrFormat(
        "  fold %d left out %s (no training window): %d test windows scored as unseen terrain, "
        "AUROC(novelty -> unseen) %s, AUROC(entropy -> unseen) %.3f\n",
        k + 1, absl::StrJoin(u->classes, ", "), u->windows,
        u->auroc_novelty ? absl::StrFormat("%.3f", *u->auroc_novelty) : "-", u->auroc_entropy);
  }
  if (cv.unseen_folds > 0) {
    progress << absl::StrFormat(
        "  the figures above cover the classes each fold trained on; counting unseen-terrain "
        "windows as errors, accuracy %.3f ± %.3f\n",
        cv.accuracy_counting_unseen.mean, cv.accuracy_counting_unseen.std);
  }
  cv.out_of_fold = poolFolds(cv.per_fold, progress);
  return cv;
}

}  // namespace regolith::classifier
