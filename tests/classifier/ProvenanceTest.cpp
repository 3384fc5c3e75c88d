#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/Provenance.h"

namespace regolith::classifier {
namespace {
namespace fs = std::filesystem;

Provenance everyFieldSet() {
  Provenance p;
  p.created_by = "regolith 0.2.0 fit";
  p.created_utc = "2026-12-17T11:20:05Z";
  p.dataset = "/data/husky/dataset.yaml";
  p.input_set = "imu,wheels";
  p.split.by = SplitBy::kRecording;
  p.split.block_seconds = 7.5;
  p.split.test_fraction = 0.25;
  p.split.validation_fraction = 0.15;
  p.split.folds = 5;
  p.split.fold = 3;
  p.split.seed = 42;
  p.split_classes = {"gravel", "rock", "sand"};  // the model's classes and one left out
  p.train_windows = 1000, p.validation_windows = 200, p.test_windows = 300;
  p.retrained_on_validation = true;
  p.training.epochs = 33;
  p.training.batch_size = 48;
  p.training.learning_rate = 3e-3;
  p.training.cosine_schedule = false;
  p.training.patience = 7;
  p.training.keep_best_epoch = false;
  p.training.average_last_epochs = 12;
  p.training.class_weighting = false;
  p.training.class_weight_power = 0.5;
  p.training.gradient_clip = 2.5;
  p.training.augment = 0.15;
  p.training.augment_gain = 0;
  p.training.augment_noise = 0.05;
  p.training.augment_offsets = "measured";
  p.training.augment_offset_scale = 0.5;
  p.training.member_offset_scales = {0, 0.25, 1};
  p.training.fit_temperature = false;
  p.training.temperature_prior_sigma = 1.5;
  p.training.seed = 11;
  p.training.trainer = "native";
  p.training.training_precision = "bf16";
  p.best_epoch = 21;
  p.temperature = 1.37;
  p.train_seconds = 95.5;
  p.train_windows_per_s = 812;
  p.test.windows = 300;
  p.test.accuracy = 0.91;
  p.test.f1_weighted = 0.9;
  p.test.ece_top_label = 0.031;
  p.test.entropy_mean = 0.22;
  p.test.mutual_info_mean = 0.012;
  p.test.auroc_error_entropy = 0.87;
  p.test.auroc_error_mutual_information = 0.74;
  p.fit = FitChoice{1200, false, 57};
  return p;
}

void expectSame(const Provenance& a, const Provenance& b) {
  EXPECT_EQ(a.created_by, b.created_by);
  EXPECT_EQ(a.created_utc, b.created_utc);
  EXPECT_EQ(a.dataset, b.dataset);
  EXPECT_EQ(a.input_set, b.input_set);
  EXPECT_EQ(a.split_classes, b.split_classes);
  EXPECT_EQ(a.training.trainer, b.training.trainer);
  EXPECT_EQ(a.training.augment_offsets, b.training.augment_offsets);
  EXPECT_EQ(a.training.member_offset_scales, b.training.member_offset_scales);
  EXPECT_EQ(a.training.training_precision, b.training.training_precision);
  // Every number, through the flat view (which covers each numeric field once).
  EXPECT_EQ(a.figures(), b.figures());
  ASSERT_EQ(a.fit.has_value(), b.fit.has_value());
}

// A bundle directory with `provenance` and a tiny network.
fs::path savedBundle(const std::string& name, const Provenance& provenance) {
  const auto dir = fs::temp_directory_path() / (name + std::to_string(::getpid()));
  fs::remove_all(dir);
  ModelSpec spec;
  spec.uq_method = "none";
  spec.filters = {4};
  spec.kernels = {3};
  auto model = TerrainClassifier::create(spec, 2, 32, 2, 1);
  EXPECT_TRUE(model.ok()) << model.status();
  BundleInfo info;
  info.model_id = "toy";
  info.spec = spec;
  info.class_names = {"rock", "sand"};
  info.input_channels = {"ax", "ay"};
  info.windows = {32, 8};
  info.normalizer = Normalizer({0, 0}, {1, 1});
  info.provenance = provenance;
  EXPECT_TRUE(ModelBundle(info, std::move(*model)).save(dir.string()).ok());
  return dir;
}

void rewriteYaml(const fs::path& dir, const std::string& from, const std::string& to) {
  std::stringstream text;
  text << std::ifstream(dir / "bundle.yaml").rdbuf();
  std::string yaml = text.str();
  const auto at = yaml.find(from);
  ASSERT_NE(at, std::string::npos) << from << " not in\n" << yaml;
  yaml.replace(at, from.size(), to);
  std::ofstream(dir / "bundle.yaml") << yaml;
}

TEST(Provenance, FiguresRoundTripEveryNumber) {
  const auto p = everyFieldSet();
  const auto figures = p.figures();
  EXPECT_DOUBLE_EQ(figures.at("test_accuracy"), 0.91);
  EXPECT_DOUBLE_EQ(figures.at("split_by_recording"), 1.0);
  EXPECT_DOUBLE_EQ(figures.at("fit_chose_defaults"), 0.0);
  const auto back = Provenance::fromFigures(figures);
  EXPECT_EQ(back.split.by, SplitBy::kRecording);
  EXPECT_EQ(back.training.seed, 11u);
  EXPECT_FALSE(back.training.cosine_schedule);
  EXPECT_FALSE(back.training.keep_best_epoch);
  EXPECT_EQ(back.training.average_last_epochs, 12);
  ASSERT_TRUE(back.fit.has_value());
  EXPECT_EQ(back.fit->study_runs, 57);
  EXPECT_EQ(back.figures(), figures);
  EXPECT_FALSE(Provenance::fromFigures({{"test_accuracy", 0.5}}).fit.has_value());
}

TEST(Provenance, TravelsInTheBundle) {
  const auto p = everyFieldSet();
  const auto dir = savedBundle("regolith_provenance_", p);
  auto info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  expectSame(info->provenance, p);
  fs::remove_all(dir);
}

// A test part without errors has no AUROC(uncertainty -> error): NaN, kept as YAML's .nan.
TEST(Provenance, AnUnmeasuredAurocStaysUnmeasuredInTheBundle) {
  auto p = everyFieldSet();
  p.test.auroc_error_entropy = std::nan("");
  p.test.auroc_error_mutual_information = std::nan("");
  const auto dir = savedBundle("regolith_provenance_nan_", p);
  auto info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_TRUE(std::isnan(info->provenance.test.auroc_error_entropy));
  EXPECT_TRUE(std::isnan(info->provenance.test.auroc_error_mutual_information));
  EXPECT_DOUBLE_EQ(info->provenance.test.accuracy, 0.91);
  fs::remove_all(dir);
}

TEST(Provenance, ReadsTheFlatMetricsOfOlderBundles) {
  Provenance none;
  none.fit.reset();
  const auto dir = savedBundle("regolith_provenance_legacy_", none);
  std::stringstream text;
  text << std::ifstream(dir / "bundle.yaml").rdbuf();
  std::string yaml = text.str();
  const auto at = yaml.find("provenance:");
  const auto next =
      yaml.find("\nidle:", at) != std::string::npos ? yaml.find("\nidle:", at) : yaml.size();
  yaml.replace(at, next - at,
               "metrics:\n  test_accuracy: 0.8\n  split_seed: 9\n  split_by_recording: 1\n"
               "  train_epochs: 12\n  fit_budget_s: 600\n  fit_chose_defaults: 1");
  std::ofstream(dir / "bundle.yaml") << yaml;
  auto info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status() << "\n" << yaml;
  const auto& p = info->provenance;
  EXPECT_DOUBLE_EQ(p.test.accuracy, 0.8);
  EXPECT_EQ(p.split.seed, 9u);
  EXPECT_EQ(p.split.by, SplitBy::kRecording);
  EXPECT_EQ(p.training.epochs, 12);
  ASSERT_TRUE(p.fit.has_value());
  EXPECT_TRUE(p.fit->chose_defaults);
  EXPECT_EQ(p.created_by, "");  // older bundles did not say
  // Figures the older bundle does not hold stay unmeasured rather than read as chance.
  EXPECT_TRUE(std::isnan(p.test.auroc_error_entropy));
  EXPECT_TRUE(std::isnan(p.test.auroc_error_mutual_information));
  fs::remove_all(dir);
}

TEST(Provenance, BundlesThatDoNotNameTheirTrainerWereTrainedByLibTorch) {
  const auto dir = savedBundle("regolith_provenance_trainer_", everyFieldSet());
  rewriteYaml(dir, "trainer: native", "note: written before the native trainer");
  auto info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->provenance.training.trainer, "libtorch");
  EXPECT_EQ(info->provenance.training.training_precision, "bf16");
  fs::remove_all(dir);
}

// Before session 21 every temperature was a maximum-likelihood fit: no prior.
TEST(Provenance, BundlesWithoutATemperaturePriorFittedWithout) {
  const auto dir = savedBundle("regolith_provenance_prior_", everyFieldSet());
  auto info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_DOUBLE_EQ(info->provenance.training.temperature_prior_sigma, 1.5);
  rewriteYaml(dir, "temperature_prior_sigma: 1.5", "note: written before the prior");
  info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_DOUBLE_EQ(info->provenance.training.temperature_prior_sigma, 0.0);
  fs::remove_all(dir);
}

// Before session 26 every class weight was the inverse frequency itself (power 1).
TEST(Provenance, BundlesWithoutAClassWeightPowerWeighedByTheInverseFrequency) {
  const auto dir = savedBundle("regolith_provenance_power_", everyFieldSet());
  auto info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_DOUBLE_EQ(info->provenance.training.class_weight_power, 0.5);
  rewriteYaml(dir, "class_weight_power: 0.5", "note: written before the power");
  info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_DOUBLE_EQ(info->provenance.training.class_weight_power, 1.0);
  fs::remove_all(dir);
}

// Before session 29 every offset's spread was uniform.
TEST(Provenance, BundlesWithoutAnOffsetSourceDrewUniformOffsets) {
  const auto dir = savedBundle("regolith_provenance_offsets_", everyFieldSet());
  auto info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->provenance.training.augment_offsets, "measured");
  rewriteYaml(dir, "augment_offsets: measured", "note: written before the offsets' source");
  info = ModelBundle::readInfo(dir.string());
  ASSERT_TRUE(info.ok()) << info.status();
  EXPECT_EQ(info->provenance.training.augment_offsets, "uniform");
  fs::remove_all(dir);
}

TEST(Provenance, ASplitThatLacksAModelClassIsRejected) {
  const auto dir = savedBundle("regolith_provenance_split_", everyFieldSet());
  rewriteYaml(dir, "[gravel, rock, sand]", "[gravel, rock]");
  auto info = ModelBundle::readInfo(dir.string());
  ASSERT_FALSE(info.ok());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(info.status().message()),
              ::testing::HasSubstr("provenance.split.classes lacks the model's class 'sand'"));
  fs::remove_all(dir);
}

TEST(Provenance, AValueOfTheWrongTypeNamesItsKey) {
  auto p = everyFieldSet();
  p.split.seed = 4242;
  const auto dir = savedBundle("regolith_provenance_bad_", p);
  rewriteYaml(dir, "seed: 4242", "seed: many");
  auto info = ModelBundle::readInfo(dir.string());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(info.status().message()), ::testing::HasSubstr("provenance.split.seed"));
  rewriteYaml(dir, "seed: many", "seed: 4242");
  rewriteYaml(dir, "by: recording", "by: sideways");
  info = ModelBundle::readInfo(dir.string());
  EXPECT_EQ(info.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(info.status().message()), ::testing::HasSubstr("provenance.split.by"));
  fs::remove_all(dir);
}

}  // namespace
}  // namespace regolith::classifier
