// `regolith eval --model DIR` on a cross-validation's folder: each fold's bundle predicts its own
// fold's part (the split its provenance records), and the figures come per fold, as the folds'
// means and out of fold, as `train --cross-validate` printed them.
#include <filesystem>
#include <fstream>
#include <iostream>

#include "CliOutput.h"
#include "ResearchCommands.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/clients/Predictions.h"

namespace regolith::clients {

namespace fs = std::filesystem;

bool isCrossValidationFolder(const std::string& dir) {
  std::error_code ec;
  return fs::is_regular_file(fs::path(dir) / "cv.json", ec) &&
         !fs::exists(fs::path(dir) / "bundle.yaml", ec);
}

namespace {

// The fold count cv.json records; FailedPrecondition naming the file.
absl::StatusOr<int> foldCount(const std::string& dir) {
  const auto path = (fs::path(dir) / "cv.json").string();
  std::ifstream in(path);
  const auto j = nlohmann::json::parse(in, nullptr, false);
  if (j.is_discarded() || !j.contains("folds") || !j["folds"].is_number_integer() ||
      j["folds"].get<int>() < 2) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": not a cross-validation summary (no integer \"folds\" >= 2)"));
  }
  return j["folds"].get<int>();
}

}  // namespace

int ResearchCommands::runFoldsEval(const classifier::EvalOptions& options) {
  if (!report_path_.empty() || eval_->count("--fold") > 0) {
    return report(absl::InvalidArgumentError(
                      absl::StrCat(model_dir_,
                                   " is a cross-validation's folder, evaluated fold by fold: "
                                   "--report and --fold take one fold's bundle (",
                                   model_dir_, "/fold-K)")),
                  "eval");
  }
  auto folds = foldCount(model_dir_);
  if (!folds.ok()) return report(folds.status(), "eval");
  std::vector<classifier::EvalResult> results;
  std::vector<classifier::FoldResult> per_fold;
  classifier::SplitBy split_by = classifier::SplitBy::kBlocks;
  for (int k = 0; k < *folds; ++k) {
    const auto fold_dir = (fs::path(model_dir_) / absl::StrCat("fold-", k)).string();
    auto split = evalSplit(fold_dir);
    if (!split.ok()) return report(split.status(), "eval");
    split_by = split->by;
    auto m = classifier::evaluateBundle(fold_dir, data_path_, data_root_, *split, options);
    if (!m.ok()) {
      return report(
          absl::Status(m.status().code(), absl::StrCat(fold_dir, ": ", m.status().message())),
          "eval");
    }
    std::cout << absl::StrFormat("fold %d/%d: %s part, %s\n", k + 1, *folds,
                                 classifier::splitPartName(m->part), m->inference_precision);
    if (m->part_trained_on) classifier::printPartTrainedOn(std::cout, m->part);
    if (m->novelty_quantiles_recomputed_from > 0) {
      classifier::printNoveltyQuantilesRecomputed(std::cout, m->novelty_quantiles_recomputed_from);
    }
    classifier::printMetrics(std::cout, m->metrics, m->class_names);
    if (m->known_flagged_share) classifier::printKnownFlagged(std::cout, *m->known_flagged_share);
    if (m->unseen) classifier::printUnseen(std::cout, *m->unseen);
    per_fold.push_back({m->metrics,
                        classifier::windowOutcomes(m->windows.prediction, m->windows.labels),
                        m->class_names, m->unseen, m->known_flagged_share});
    results.push_back(std::move(*m));
  }
  const auto cv = classifier::summariseFoldResults(
      split_by, std::move(per_fold),
      results.front().novelty_false_alarm.value_or(classifier::NoveltyModel::kDefaultFalseAlarm),
      std::cout);
  if (!predictions_path_.empty()) {
    std::vector<const classifier::EvalResult*> rows;
    for (const auto& r : results) rows.push_back(&r);
    if (auto s = writeFoldPredictions(predictions_path_, rows); !s.ok()) return report(s, "eval");
  }
  auto j = classifier::crossValidationJson(cv);
  j["inference_precision"] = results.front().inference_precision;
  j["part"] = classifier::splitPartName(results.front().part);
  j["part_trained_on"] = results.front().part_trained_on;
  if (options.novelty_false_alarm > 0) j["novelty_false_alarm"] = options.novelty_false_alarm;
  writeJson(json_path_, j);
  return 0;
}

}  // namespace regolith::clients
