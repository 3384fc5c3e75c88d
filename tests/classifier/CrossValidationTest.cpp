// A split that leaves a class without training windows (whole recordings held out, a class with
// one recording): the fold's model leaves the class out, its test windows are scored as unseen
// terrain, and `regolith eval` re-creates that split, not one over the model's classes alone.
#include <gmock/gmock.h>
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <fstream>
#include <sstream>

#include "../ScratchDir.h"
#include "nlohmann/json.hpp"
#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/Training.h"

namespace regolith::classifier {
namespace {

// Three classes; class 1 ("b") has no training window. Each window's one sample holds its row
// number in its part, so the rows can be followed.
TrainingData threeClassesOneUntrained() {
  TrainingData d;
  d.dataset.class_names = {"a", "b", "c"};
  const auto part = [](std::vector<std::int32_t> labels) {
    WindowBatch b;
    b.count = static_cast<int>(labels.size());
    b.channels = 1, b.window = 1;
    b.labels = std::move(labels);
    for (int i = 0; i < b.count; ++i) b.data.push_back(static_cast<float>(i));
    return b;
  };
  d.parts.train = part({0, 2, 0, 2});
  d.parts.validation = part({1, 0, 2});
  d.parts.test = part({1, 2, 1, 0});
  for (int i = 0; i < 4; ++i) d.parts.test_windows.push_back({static_cast<std::size_t>(i), i, 0});
  for (int i = 0; i < 3; ++i)
    d.parts.validation_windows.push_back({static_cast<std::size_t>(i), i, 0});
  return d;
}

TEST(UntrainedClasses, AreLeftOutWithTheirTestWindowsKeptApart) {
  auto d = threeClassesOneUntrained();
  ASSERT_TRUE(leaveOutUntrainedClasses(d).ok());
  EXPECT_EQ(d.dataset.class_names, (std::vector<std::string>{"a", "c"}));
  EXPECT_EQ(d.split_classes, (std::vector<std::string>{"a", "b", "c"}));
  EXPECT_EQ(d.leftOutClasses(), (std::vector<std::string>{"b"}));
  EXPECT_EQ(d.parts.train.labels, (std::vector<std::int32_t>{0, 1, 0, 1}));
  // Validation row 0 (class b) is dropped; rows 1 and 2 stay, renumbered.
  EXPECT_EQ(d.parts.validation.labels, (std::vector<std::int32_t>{0, 1}));
  EXPECT_EQ(std::vector<float>(d.parts.validation.data.begin(), d.parts.validation.data.end()),
            (std::vector<float>{1, 2}));
  ASSERT_EQ(d.parts.validation_windows.size(), 2u);  // their origins follow them
  EXPECT_EQ(d.parts.validation_windows[0].recording, 1u);
  // Test rows 1 and 3 stay known (with their origins); rows 0 and 2 are unseen terrain,
  // labelled by the split's classes.
  EXPECT_EQ(d.parts.test.labels, (std::vector<std::int32_t>{1, 0}));
  EXPECT_EQ(std::vector<float>(d.parts.test.data.begin(), d.parts.test.data.end()),
            (std::vector<float>{1, 3}));
  ASSERT_EQ(d.parts.test_windows.size(), 2u);
  EXPECT_EQ(d.parts.test_windows[1].recording, 3u);
  EXPECT_EQ(d.unseen_test.labels, (std::vector<std::int32_t>{1, 1}));
  EXPECT_EQ(std::vector<float>(d.unseen_test.data.begin(), d.unseen_test.data.end()),
            (std::vector<float>{0, 2}));

  auto untouched = threeClassesOneUntrained();
  untouched.parts.train.labels = {0, 1, 2, 2};
  ASSERT_TRUE(leaveOutUntrainedClasses(untouched).ok());
  EXPECT_TRUE(untouched.split_classes.empty());
  EXPECT_EQ(untouched.parts.test.count, 4);
}

TEST(UntrainedClasses, FewerThanTwoTrainedClassesIsAnErrorNamingTheSplit) {
  auto d = threeClassesOneUntrained();
  d.parts.train.labels = {2, 2, 2, 2};
  const auto s = leaveOutUntrainedClasses(d);
  EXPECT_EQ(s.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_THAT(std::string(s.message()), ::testing::HasSubstr("1 class (c)"));
  EXPECT_THAT(std::string(s.message()), ::testing::HasSubstr("--split-by"));
}

// Vulpi's DIRT_ROAD has a single recording, so with whole recordings held out exactly one fold
// tests on it without ever training on it.
TEST(UntrainedClasses, RecordingFoldsScoreAClassWithOneRecordingAsUnseenTerrain) {
  testing::ScratchDir dir("regolith_cv_unseen");
  TrainingJob job;
  job.data = std::string(REGOLITH_SOURCE_DIR) + "/data/specs/vulpi.yaml";
  job.out_dir = dir.path().string();
  job.windows = {100, 25};
  job.split.by = SplitBy::kRecording;
  job.split.folds = 3;
  job.model.uq_method = "none";  // one deterministic pass: eval must give the same numbers
  job.model.filters = {8, 8};
  job.training.epochs = 2;
  std::ostringstream progress;
  auto cv = crossValidate(job, progress);
  ASSERT_TRUE(cv.ok()) << cv.status() << "\n" << progress.str();
  const std::vector<std::string> all = {"CONCRETE", "DIRT_ROAD", "PLOUGHED", "UNPLOUGHED"};
  int with_unseen = -1, unseen_folds = 0;
  for (int k = 0; k < job.split.folds; ++k) {
    const auto& f = cv->per_fold[static_cast<std::size_t>(k)];
    const bool trained_on_dirt = f.class_names == all;
    if (!trained_on_dirt) {
      EXPECT_EQ(f.class_names, (std::vector<std::string>{"CONCRETE", "PLOUGHED", "UNPLOUGHED"}));
    }
    if (!f.unseen) continue;
    ++unseen_folds, with_unseen = k;
    EXPECT_FALSE(trained_on_dirt);
    EXPECT_EQ(f.unseen->classes, (std::vector<std::string>{"DIRT_ROAD"}));
    EXPECT_GT(f.unseen->windows, 100);  // 81 s of windows every 0.5 s
    ASSERT_TRUE(f.unseen->auroc_novelty.has_value());
    EXPECT_EQ(f.test.confusion.size(), 3u);
  }
  ASSERT_EQ(unseen_folds, 1) << progress.str();
  EXPECT_EQ(cv->unseen_folds, 1);
  EXPECT_LT(cv->accuracy_counting_unseen.mean, cv->accuracy.mean);
  EXPECT_THAT(progress.str(), ::testing::HasSubstr("DIRT_ROAD has no training window"));

  // cv.json carries each fold's classes and its unseen terrain.
  std::ifstream in(dir / "cv.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["unseen_folds"], 1);
  const auto& fold = j["per_fold"][static_cast<std::size_t>(with_unseen)];
  EXPECT_EQ(fold["class_names"].size(), 3u);
  EXPECT_EQ(fold["unseen_terrain"]["classes"], nlohmann::json::array({"DIRT_ROAD"}));

  // The out-of-fold figures pool every fold's test windows (those of the classes each fold
  // trained on), 3- and 4-class models alike: the accuracy is the folds' window-weighted one.
  int windows = 0;
  double right = 0;
  for (const auto& f : cv->per_fold)
    windows += f.test.windows, right += f.test.accuracy * f.test.windows;
  EXPECT_EQ(cv->out_of_fold.windows, windows);
  EXPECT_NEAR(cv->out_of_fold.accuracy, right / windows, 1e-9);
  EXPECT_LT(cv->out_of_fold.ece_top_label_floor, cv->ece_top_label_floor.mean);
  EXPECT_GT(cv->out_of_fold.nll, 0);
  EXPECT_EQ(j["out_of_fold"]["windows"], windows);
  EXPECT_DOUBLE_EQ(j["out_of_fold"]["ece_top_label"].get<double>(), cv->out_of_fold.ece_top_label);
  EXPECT_THAT(progress.str(), ::testing::HasSubstr("out of fold (all"));

  // The bundle knows the classes its split was cut over; eval re-creates that split (the same
  // test windows, the same figures) and scores DIRT_ROAD's windows as unseen terrain.
  const auto fold_dir = dir / ("fold-" + std::to_string(with_unseen));
  auto info = ModelBundle::readInfo(fold_dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->provenance.split_classes, all);
  SplitOptions split = job.split;
  split.fold = with_unseen;
  auto eval = evaluateBundle(fold_dir.string(), job.data, "", split);
  ASSERT_TRUE(eval.ok()) << eval.status();
  const auto& f = cv->per_fold[static_cast<std::size_t>(with_unseen)];
  EXPECT_EQ(eval->metrics.confusion, f.test.confusion);
  EXPECT_DOUBLE_EQ(eval->metrics.accuracy, f.test.accuracy);
  ASSERT_TRUE(eval->unseen.has_value());
  EXPECT_EQ(eval->unseen->windows, f.unseen->windows);
  EXPECT_EQ(eval->unseen->classes, f.unseen->classes);
  EXPECT_NEAR(eval->unseen->auroc_entropy, f.unseen->auroc_entropy, 1e-9);
  // The novelty flag's false alarms on the fold's test part are eval's known_flagged_share
  // (the same deterministic model on the same known windows).
  ASSERT_TRUE(eval->known_flagged_share.has_value());
  ASSERT_TRUE(f.known_flagged_share.has_value());
  EXPECT_DOUBLE_EQ(*f.known_flagged_share, *eval->known_flagged_share);
}

// Every fold reports its novelty flag's false alarms on its test part (validation has the job's
// share by construction, 10 % here), and cross-validation their mean, in cv.json and on the
// progress stream.
TEST(CrossValidation, ReportsTheNoveltyFalseAlarmsOfEveryFoldsTestPart) {
  testing::ScratchDir dir("regolith_cv_false_alarms");
  TrainingJob job;
  job.data = std::string(REGOLITH_SOURCE_DIR) + "/data/specs/vulpi.yaml";
  job.out_dir = dir.path().string();
  job.windows = {100, 25};
  job.split.block_seconds = 5;
  job.split.folds = 3;
  job.model.uq_method = "none";
  job.model.filters = {8, 8};
  job.training.epochs = 2;
  job.novelty_false_alarm = 0.1;
  std::ostringstream progress;
  auto cv = crossValidate(job, progress);
  ASSERT_TRUE(cv.ok()) << cv.status() << "\n" << progress.str();
  ASSERT_EQ(cv->novelty_folds, 3);
  std::vector<double> shares;
  for (int k = 0; k < job.split.folds; ++k) {
    const auto& f = cv->per_fold[static_cast<std::size_t>(k)];
    ASSERT_TRUE(f.known_flagged_share.has_value()) << "fold " << k;
    shares.push_back(*f.known_flagged_share);
    // The share is a count of the fold's test windows, and eval's figure for the same bundle.
    const double flagged = *f.known_flagged_share * f.test.windows;
    EXPECT_NEAR(flagged, std::round(flagged), 1e-6) << "fold " << k;
    SplitOptions split = job.split;
    split.fold = k;
    auto eval = evaluateBundle((dir / ("fold-" + std::to_string(k))).string(), job.data, "", split);
    ASSERT_TRUE(eval.ok()) << eval.status();
    ASSERT_TRUE(eval->known_flagged_share.has_value());
    EXPECT_DOUBLE_EQ(*f.known_flagged_share, *eval->known_flagged_share) << "fold " << k;
  }
  const double mean = (shares[0] + shares[1] + shares[2]) / 3;
  EXPECT_NEAR(cv->known_flagged_share.mean, mean, 1e-12);
  EXPECT_GT(*std::max_element(shares.begin(), shares.end()), 0.0);  // a tiny model flags some
  std::ifstream in(dir / "cv.json");
  const auto j = nlohmann::json::parse(in);
  EXPECT_EQ(j["novelty_folds"], 3);
  EXPECT_DOUBLE_EQ(j["known_flagged_share_mean"].get<double>(), mean);
  for (int k = 0; k < 3; ++k)
    EXPECT_DOUBLE_EQ(
        j["per_fold"][static_cast<std::size_t>(k)]["known_flagged_share"].get<double>(),
        shares[static_cast<std::size_t>(k)]);
  EXPECT_THAT(progress.str(), ::testing::HasSubstr("novelty flag on the test parts: "));
  EXPECT_THAT(progress.str(), ::testing::HasSubstr("of known-terrain windows (false alarms)"));
  EXPECT_THAT(progress.str(), ::testing::HasSubstr("(false alarms; 10 % of validation by "
                                                   "construction)"));
  auto fold = ModelBundle::readInfo((dir / "fold-0").string());
  ASSERT_TRUE(fold.ok()) << fold.status();
  ASSERT_TRUE(fold->novelty.has_value());
  EXPECT_DOUBLE_EQ(fold->novelty->false_alarm, 0.1);
}

// A fold with every test window right has no errors to rank: its AUROC is undefined (null in
// cv.json, "n/a" printed), and the mean is over the folds that have both kinds.
TEST(CrossValidation, AFoldWithoutErrorsHasNoAurocToReport) {
  const auto fold = [](std::vector<std::int32_t> labels) {
    // Two windows, p = (0.9, 0.1) and (0.3, 0.7): labels {0, 1} are both right.
    const Prediction p =
        summarisePasses(std::vector<float>{0.9f, 0.1f, 0.3f, 0.7f, 0.6f, 0.4f}.data(), 1, 3, 2);
    FoldResult f;
    f.test = computeMetrics(p, labels, 2);
    f.outcomes = windowOutcomes(p, labels);
    f.class_names = {"sand", "rock"};
    return f;
  };
  std::vector<FoldResult> folds = {fold({0, 1, 0}), fold({0, 1, 1})};
  ASSERT_TRUE(std::isnan(folds[0].test.auroc_error_entropy));
  const double ranked = folds[1].test.auroc_error_entropy;  // the wrong window is the least sure
  ASSERT_DOUBLE_EQ(ranked, 1.0);
  std::ostringstream progress;
  const auto cv = summariseFoldResults(SplitBy::kRecording, folds, 0.05, progress);
  EXPECT_EQ(cv.auroc_folds, 1);
  EXPECT_DOUBLE_EQ(cv.auroc_error_entropy.mean, ranked);
  const auto j = crossValidationJson(cv);
  EXPECT_TRUE(j["per_fold"][0]["auroc_error_entropy"].is_null()) << j["per_fold"][0].dump();
  EXPECT_TRUE(j["per_fold"][0]["auroc_error_mutual_information"].is_null());
  EXPECT_DOUBLE_EQ(j["per_fold"][1]["auroc_error_entropy"].get<double>(), ranked);
  EXPECT_DOUBLE_EQ(j["auroc_error_entropy_mean"].get<double>(), ranked);
  auto back = metricsFromJson(j["per_fold"][0], {"sand", "rock"});
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_TRUE(std::isnan(back->auroc_error_entropy));
  std::ostringstream printed;
  printMetrics(printed, folds[0].test, {"sand", "rock"});
  EXPECT_THAT(printed.str(),
              ::testing::HasSubstr("AUROC(entropy -> error) n/a (no errors to rank)"));
  EXPECT_EQ(aurocText(0.8766), "0.877");

  // No fold with errors: no mean either, rather than a 0.5 that reads as chance.
  const auto perfect =
      summariseFoldResults(SplitBy::kRecording, {folds[0], folds[0]}, 0.05, progress);
  EXPECT_EQ(perfect.auroc_folds, 0);
  const auto none = crossValidationJson(perfect);
  EXPECT_TRUE(none["auroc_error_entropy_mean"].is_null()) << none.dump();
  EXPECT_THAT(progress.str(), ::testing::HasSubstr("AUROC(entropy -> error) n/a"));
}

}  // namespace
}  // namespace regolith::classifier
