#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <algorithm>
#include <filesystem>
#include <fstream>
#include <set>
#include <sstream>

#include "../SmallSite.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/Training.h"
#include "regolith/tuning/Fit.h"
#include "regolith/tuning/TrainingStudy.h"

namespace regolith::tuning {
namespace {
namespace fs = std::filesystem;

TEST(StudyGrid, RejectsABadCombinationBeforeTrainingAnything) {
  const auto dir = fs::temp_directory_path() / "regolith_grid_test";
  fs::remove_all(dir);
  fs::create_directories(dir);
  std::ofstream(dir / "grid.yaml")
      << "inputs: [imu]\nuq: [mc-dropout, magic]\narchitectures: [cnn]\n"
         "sequences: [{window: 85, step: 5}]\n";
  TrainingStudyJob t;
  t.train.data = "/nonexistent/spec.yaml";  // never reached
  t.study.out_dir = (dir / "out").string();
  auto r = gridStudies(t, (dir / "grid.yaml").string());
  EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(r.status().message().find("imu-magic-cnn-w85-s5"), std::string::npos) << r.status();
  EXPECT_FALSE(fs::exists(dir / "out" / "imu-mc-dropout-cnn-w85-s5")) << "nothing ran";
  fs::remove_all(dir);
}

// `regolith fit`'s mixture of front ends: an ensemble's last member reads raw+spectrogram, the
// others raw, with the gap head that member needs; a single network stays raw. A later plain
// front end replaces the mixture.
TEST(ApplyConfig, TheMixedEnsembleMakesTheLastMemberReadTheSpectrogram) {
  Config mixed;
  mixed.categories = {{"front_end", kMixedFrontEnds}, {"head", "flatten"}};
  classifier::ModelSpec ensemble;  // the defaults: 3 members
  ensemble.head = "flatten";
  classifier::TrainOptions training;
  applyConfig(mixed, ensemble, training);
  EXPECT_EQ(ensemble.front_end, "raw");
  EXPECT_THAT(ensemble.member_front_ends, ::testing::ElementsAre("raw", "raw", "raw+spectrogram"));
  EXPECT_EQ(ensemble.head, "gap");
  ensemble.spectrogram_frame = 16, ensemble.spectrogram_hop = 8;
  EXPECT_TRUE(classifier::validateModelSpec(ensemble, 4, 100, 3).ok());

  classifier::ModelSpec single;
  single.uq_method = "mc-dropout";
  applyConfig(mixed, single, training);
  EXPECT_EQ(single.front_end, "raw");
  EXPECT_TRUE(single.member_front_ends.empty());
  EXPECT_EQ(single.head, "flatten");

  Config plain;
  plain.categories = {{"front_end", "spectrogram"}};
  applyConfig(plain, ensemble, training);
  EXPECT_EQ(ensemble.front_end, "spectrogram");
  EXPECT_TRUE(ensemble.member_front_ends.empty());
}

// `regolith fit` retrains the best full-budget run that beats the defaults and whose
// retraining, at its pace in the study, fits in what is left of the budget.
TEST(Fit, RetrainsTheBestRunWhoseRetrainingFitsTheBudget) {
  const auto run = [](double budget, double loss, double seconds, int best_epoch,
                      bool complete = true) {
    RunRecord r;
    r.budget = budget, r.loss = loss, r.seconds = seconds;
    r.metrics = {{"best_epoch", best_epoch}, {"temperature", 1.2}};
    if (complete) r.metrics["validation_entropy_nats"] = std::vector<double>{0.1};
    return r;
  };
  std::vector<RunRecord> runs = {run(30, 0.2, 600, 30),  // retrains in 600 / 30 * 30 * 1.5 = 900 s
                                 run(30, 0.3, 60, 10),   // 60 / 30 * 10 * 1.5 = 30 s
                                 run(10, 0.1, 10, 10),   // not the full budget
                                 run(30, 0.15, 60, 10),  // failed
                                 run(30, 0.12, 60, 10, /*complete=*/false)};
  runs[3].failed = true;
  EXPECT_EQ(runToRetrain(runs, 30, 0.5, 1.5, 1000), std::optional<std::size_t>(0));
  EXPECT_EQ(runToRetrain(runs, 30, 0.5, 1.5, 900), std::optional<std::size_t>(0)) << "just fits";
  EXPECT_EQ(runToRetrain(runs, 30, 0.5, 1.5, 500), std::optional<std::size_t>(1))
      << "the best run would take 900 s";
  EXPECT_EQ(runToRetrain(runs, 30, 0.5, 1.5, 10), std::nullopt);
  EXPECT_EQ(runToRetrain(runs, 30, 0.25, 1.5, 500), std::nullopt) << "0.3 does not beat 0.25";
}

// `regolith fit`'s level offsets: a scale turns on the measured offsets at that scale for every
// member; "given" leaves the job's own augmentation, whatever it is.
TEST(ApplyConfig, TheLevelOffsetsChoiceSetsTheMeasuredScaleOrLeavesTheGivenOnes) {
  classifier::ModelSpec spec;
  classifier::TrainOptions training;  // the defaults: no augmentation
  training.member_offset_scales = {0, 0, 1};
  Config quarter;
  quarter.categories = {{"level_offsets", "0.25"}};
  applyConfig(quarter, spec, training);
  EXPECT_EQ(training.augment_offsets, "measured");
  EXPECT_DOUBLE_EQ(training.augment_offset_scale, 0.25);
  EXPECT_TRUE(training.member_offset_scales.empty()) << "one scale for every member";

  classifier::TrainOptions given;
  given.augment = 0.2;
  Config keep;
  keep.categories = {{"level_offsets", "given"}};
  applyConfig(keep, spec, given);
  EXPECT_EQ(given.augment_offsets, "uniform");
  EXPECT_DOUBLE_EQ(given.augment, 0.2);
  EXPECT_DOUBLE_EQ(given.augment_offset_scale, 1.0);
  for (const char* choice : kLevelOffsetChoices) {
    classifier::TrainOptions t;
    Config c;
    c.categories = {{"level_offsets", choice}};
    applyConfig(c, spec, t);
    EXPECT_EQ(t.augment_offsets, std::string(choice) == "given" ? "uniform" : "measured") << choice;
  }
}

TEST(Tune, RunsAResumableStudyAndWritesALoadableIncumbent) {
  const auto dir = fs::temp_directory_path() / ("regolith_tune_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto logs = regolith::testing::simulateSmallSite(dir);
  ASSERT_TRUE(logs.ok()) << logs.status();
  const auto space = dir / "space.yaml";
  // A narrow space keeps the runs fast.
  std::ofstream(space)
      << "parameters:\n"
         "  - {name: conv_layers, type: int, low: 1, high: 2}\n"
         "  - {name: filters_1, type: int, low: 4, high: 8}\n"
         "  - {name: filters_2, type: int, low: 4, high: 8, parent: conv_layers, at_least: 2}\n";
  TrainingStudyJob t;
  t.train.data = *logs;
  t.train.model.mc_samples = 4;
  t.space_yaml = space.string();
  t.study.min_budget = 1, t.study.max_budget = 3, t.study.eta = 3;
  t.study.iterations = 2;  // brackets [3 x 1, 1 x 3] and [2 x 3]
  t.study.workers = 2;
  t.study.out_dir = (dir / "study").string();
  std::ostringstream log;
  auto summary = runTrainingStudy(t, log);
  ASSERT_TRUE(summary.ok()) << summary.status() << log.str();
  EXPECT_EQ((*summary)["runs"].get<int>(), 6);
  EXPECT_EQ((*summary)["resumed_runs"].get<int>(), 0);
  ASSERT_TRUE(summary->contains("incumbent"));
  auto bundle = classifier::ModelBundle::load((dir / "study" / "incumbent").string());
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  EXPECT_EQ(bundle->info().spec.mc_samples, 4);

  std::ostringstream again;
  auto resumed = runTrainingStudy(t, again);
  ASSERT_TRUE(resumed.ok()) << resumed.status();
  EXPECT_EQ((*resumed)["resumed_runs"].get<int>(), 6) << again.str();
  EXPECT_THAT(again.str(), ::testing::HasSubstr("6 finished runs found"));
  EXPECT_EQ((*resumed)["incumbent"]["config_id"], (*summary)["incumbent"]["config_id"]);
  fs::remove_all(dir);
}

// `train --retrain-on-validation`: the run trains and chooses on the validation part as
// always, then the network trains again on training + validation for each member's best
// epoch, on the run's schedule, with the run's temperature, and keeps all four novelty signals.
TEST(RetrainOnValidation, RepeatsTheRunOnTrainingAndValidationWithItsTemperature) {
  const auto dir = fs::temp_directory_path() / ("regolith_retrain_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  auto logs = regolith::testing::simulateSmallSite(dir);
  ASSERT_TRUE(logs.ok()) << logs.status();
  classifier::TrainingJob job;
  job.data = *logs;
  job.training.epochs = 4;
  job.model.mc_samples = 4;
  job.out_dir = (dir / "run").string();
  std::ostringstream quiet;
  auto run = classifier::trainBundle(job, quiet);
  ASSERT_TRUE(run.ok()) << run.status();
  job.retrain_on_validation = true;
  job.out_dir = (dir / "retrained").string();
  std::ostringstream log;
  auto retrained = classifier::trainBundle(job, log);
  ASSERT_TRUE(retrained.ok()) << retrained.status();
  EXPECT_THAT(log.str(), ::testing::HasSubstr("retrained on training + validation"));

  const auto& member_best = run->report.member_best_epochs;
  ASSERT_EQ(member_best.size(), 3u) << "the defaults' three members";
  EXPECT_EQ(retrained->report.member_best_epochs, member_best) << "the same run chose them";
  auto bundle = classifier::ModelBundle::load(job.out_dir);
  ASSERT_TRUE(bundle.ok()) << bundle.status();
  const auto& p = bundle->info().provenance;
  EXPECT_EQ(p.training.member_epochs, member_best);
  EXPECT_EQ(p.training.epochs, *std::max_element(member_best.begin(), member_best.end()));
  EXPECT_EQ(p.training.schedule_epochs, 4) << "the run's schedule, stopped at each best epoch";
  EXPECT_EQ(p.train_windows, static_cast<int>(run->train_windows + run->validation_windows));
  EXPECT_EQ(p.validation_windows, 0) << "nothing is held out from the final network";
  EXPECT_NEAR(bundle->info().spec.temperature, run->report.temperature, 1e-6);
  ASSERT_TRUE(bundle->info().novelty.has_value());
  EXPECT_TRUE(bundle->info().novelty->feature_density.has_value());
  EXPECT_TRUE(bundle->info().novelty->waveform.has_value());
  EXPECT_EQ(retrained->test.windows, run->test.windows) << "the same test part";
  fs::remove_all(dir);
}

TEST(StudyGrid, ExpandsEveryCombinationIntoItsOwnFolder) {
  const auto dir = fs::temp_directory_path() / ("regolith_grid_ok_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "grid.yaml")
      << "inputs: [imu, fused]\nuq: [mc-dropout]\narchitectures: [cnn, lstm]\n"
         "sequences: [{window: 85, step: 5}, {window: 85, step: 5, subsample: 2}]\n";
  TrainingStudyJob base;
  base.study.out_dir = (dir / "out").string();
  auto studies = gridStudies(base, (dir / "grid.yaml").string());
  ASSERT_TRUE(studies.ok()) << studies.status();
  ASSERT_EQ(studies->size(), 8u);
  EXPECT_EQ(fs::path((*studies)[0].study.out_dir).filename(), "imu-mc-dropout-cnn-w85-s5");
  EXPECT_EQ(fs::path((*studies)[7].study.out_dir).filename(), "fused-mc-dropout-lstm-w85-s5-f2");
  EXPECT_EQ((*studies)[7].train.windows.stride, 2);
  EXPECT_EQ((*studies)[7].train.model.architecture, "lstm");
  fs::remove_all(dir);
}

TEST(StudyGrid, ThePaperGridIsItsTwoHundredSixteenValidStudies) {
  TrainingStudyJob base;
  base.study.out_dir = "paper-studies";
  auto studies =
      gridStudies(base, std::string(REGOLITH_SOURCE_DIR) + "/data/specs/paper-grid.yaml");
  ASSERT_TRUE(studies.ok()) << studies.status();
  EXPECT_EQ(studies->size(), 216u);
  std::set<std::string> names;
  for (const auto& s : *studies) names.insert(fs::path(s.study.out_dir).filename().string());
  EXPECT_EQ(names.size(), 216u) << "every study in a folder of its own";
  EXPECT_TRUE(names.count("joints-flipout-encoder-w63-s100-f16"));
}

TEST(StudyGrid, NamesTheRowOfABadSequence) {
  const auto dir = fs::temp_directory_path() / ("regolith_grid_bad_" + std::to_string(::getpid()));
  fs::create_directories(dir);
  std::ofstream(dir / "grid.yaml") << "sequences: [{window: 85, step: 5}, {window: 85}]\n";
  TrainingStudyJob base;
  auto studies = gridStudies(base, (dir / "grid.yaml").string());
  EXPECT_EQ(studies.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(studies.status().message()), ::testing::HasSubstr("sequences[1]"));
  fs::remove_all(dir);
}

// fit's final parts: every validation unit on one side, each class's units alternating, the
// first calibrating; no window lost or doubled.
TEST(Fit, FinalFitDealsEachClasssValidationUnitsAlternatelyStartingWithCalibration) {
  classifier::WindowBatch v;
  // unit: 4 4 7 7 9 2 2 5 ; class: 0 0 0 0 1 0 0 1
  v.units = {4, 4, 7, 7, 9, 2, 2, 5};
  v.labels = {0, 0, 0, 0, 1, 0, 0, 1};
  v.count = 8;
  const auto rows = finalFitRows(v);
  // class 0: units 4 (calibration), 7 (training), 2 (calibration); class 1: 9 (cal), 5 (train).
  EXPECT_EQ(rows.calibration, (std::vector<int>{0, 1, 4, 5, 6}));
  EXPECT_EQ(rows.training, (std::vector<int>{2, 3, 7}));
  // Units unknown: the recordings stand in for them.
  v.units.clear();
  v.recordings = {1, 1, 1, 3, 3, 3, 3, 3};
  v.labels = {0, 0, 0, 0, 0, 0, 0, 0};
  const auto by_recording = finalFitRows(v);
  EXPECT_EQ(by_recording.calibration, (std::vector<int>{0, 1, 2}));
  EXPECT_EQ(by_recording.training, (std::vector<int>{3, 4, 5, 6, 7}));
}

}  // namespace
}  // namespace regolith::tuning
