#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>
#include <sstream>

#include "FastPathChecks.h"
#include "regolith/classifier/ChannelLevels.h"
#include "regolith/classifier/Dataset.h"
#include "regolith/classifier/DatasetLoader.h"
#include "regolith/classifier/Metrics.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {
namespace {

// Two separable classes: class 1 windows carry a strong sinusoid on channel 0.
WindowBatch toyBatch(int count, int channels, int window, std::uint64_t seed) {
  std::mt19937 rng(static_cast<unsigned>(seed));
  std::normal_distribution<float> noise(0, 0.3f);
  WindowBatch b;
  b.count = count, b.channels = channels, b.window = window;
  b.data.resize(static_cast<std::size_t>(count) * channels * window);
  for (int i = 0; i < count; ++i) {
    const int label = i % 2;
    b.labels.push_back(label);
    for (int c = 0; c < channels; ++c) {
      for (int t = 0; t < window; ++t) {
        const float signal = (label == 1 && c == 0) ? 1.5f * std::sin(0.5f * t) : 0.f;
        b.window_data(i)[c * window + t] = signal + noise(rng);
      }
    }
  }
  return b;
}

// Six epochs at a high rate: enough for the toy problem, quick for a unit test.
TrainOptions shortTraining() {
  TrainOptions o;
  o.epochs = 6;
  o.learning_rate = 1e-2;
  o.seed = 3;
  return o;
}

ModelSpec tinySpec(const std::string& uq) {
  ModelSpec s;
  s.uq_method = uq;
  s.filters = {8, 8};
  s.kernels = {5, 3};
  s.pool = 2;
  s.dropout = 0.3f;
  s.mc_samples = 10;
  return s;
}

// Trains tinySpec("none") (one deterministic pass) with `o`: the kept model's NLL on
// `validation`, and the training's report.
double trainedNll(const WindowBatch& train, const WindowBatch& validation, const TrainOptions& o,
                  TrainReport& report) {
  auto model = TerrainClassifier::create(tinySpec("none"), 3, 64, 2, 3);
  EXPECT_TRUE(model.ok());
  if (!model.ok()) return std::nan("");
  auto r = model->train(train, validation, o);
  EXPECT_TRUE(r.ok()) << r.status();
  if (!r.ok()) return std::nan("");
  report = *r;
  auto p = model->predict(validation);
  EXPECT_TRUE(p.ok());
  return computeMetrics(*p, validation.labels, 2).nll;
}

TEST(TerrainClassifier, McPredictionHasShapeAndPassesDiffer) {
  auto model = TerrainClassifier::create(tinySpec("mc-dropout"), 3, 64, 2, 1);
  ASSERT_TRUE(model.ok()) << model.status();
  const auto batch = toyBatch(5, 3, 64, 1);
  auto p = model->predict(batch);
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->windows(), 5);
  EXPECT_EQ(p->mean_probabilities.cols(), 2);
  EXPECT_EQ(p->mc_samples, 10);
  for (int i = 0; i < 5; ++i) {
    EXPECT_NEAR(p->mean_probabilities.row(i).sum(), 1.0f, 1e-5);
    EXPECT_GT(p->pass_spread[i], 0) << "MC passes of window " << i << " are identical";
    EXPECT_GE(p->mutual_information[i], 0);
  }
}

TEST(TerrainClassifier, DeterministicModeGivesIdenticalPasses) {
  auto model = TerrainClassifier::create(tinySpec("none"), 3, 64, 2, 1);
  ASSERT_TRUE(model.ok());
  auto p = model->predict(toyBatch(4, 3, 64, 2));
  ASSERT_TRUE(p.ok());
  EXPECT_EQ(p->mc_samples, 1);
  for (int i = 0; i < 4; ++i) EXPECT_FLOAT_EQ(p->mutual_information[i], 0);
}

TEST(TerrainClassifier, TrainingLowersLossAndLearnsToySignal) {
  auto model = TerrainClassifier::create(tinySpec("mc-dropout"), 3, 64, 2, 3);
  ASSERT_TRUE(model.ok());
  TrainOptions o = shortTraining();
  o.temperature_prior_sigma = 0;
  auto report = model->train(toyBatch(128, 3, 64, 4), toyBatch(32, 3, 64, 5), o);
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_GE(report->epochs.size(), 2u);
  EXPECT_LT(report->epochs.back().train_loss, report->epochs.front().train_loss);
  const auto test = toyBatch(64, 3, 64, 6);
  auto p = model->predict(test);
  ASSERT_TRUE(p.ok());
  int right = 0;
  for (int i = 0; i < test.count; ++i) right += p->predictedClass(i) == test.labels[i];
  EXPECT_GT(right, 56) << "accuracy on a separable toy problem";
  // Validation windows read without error keep lowering the NLL as every pass sharpens, so the
  // maximum-likelihood fit (no prior) ends at the search's lower bound (what trainBundle warns
  // about).
  EXPECT_LT(report->validation_nll_after_temperature, report->validation_nll_before_temperature);
  EXPECT_TRUE(report->temperature_at_lower_bound)
      << "T " << report->temperature << ", validation NLL "
      << report->validation_nll_before_temperature << " -> "
      << report->validation_nll_after_temperature;
  EXPECT_LT(report->temperature, 0.1);

  // With a few validation labels wrong, sharpening costs NLL: the fit stays inside the range.
  auto noisy = toyBatch(32, 3, 64, 5);
  for (int i = 0; i < 4; ++i) noisy.labels[i] = 1 - noisy.labels[i];
  auto again = TerrainClassifier::create(tinySpec("mc-dropout"), 3, 64, 2, 3);
  ASSERT_TRUE(again.ok());
  auto noisy_report = again->train(toyBatch(128, 3, 64, 4), noisy, o);
  ASSERT_TRUE(noisy_report.ok()) << noisy_report.status();
  EXPECT_FALSE(noisy_report->temperature_at_lower_bound) << "T " << noisy_report->temperature;
  EXPECT_GT(noisy_report->temperature, 2 * kMinTemperature);
}

// The best validation epoch's weights are restored by default; --last-epoch keeps the last
// epoch's. One deterministic pass and no temperature, so the final model's validation NLL is
// exactly an epoch's reported validation loss: the lowest, or the last.
TEST(TerrainClassifier, KeepsTheBestValidationEpochOrTheLast) {
  auto validation = toyBatch(32, 3, 64, 5);
  for (int i = 0; i < 8; ++i) validation.labels[i] = 1 - validation.labels[i];  // overfit shows
  TrainOptions o;
  o.epochs = 8;
  o.learning_rate = 2e-2;
  o.cosine_schedule = false;
  o.seed = 3;
  o.fit_temperature = false;
  const auto finalNll = [&](bool keep_best, TrainReport& report) {
    o.keep_best_epoch = keep_best;
    return trainedNll(toyBatch(128, 3, 64, 4), validation, o, report);
  };
  TrainReport best, last;
  const double best_nll = finalNll(true, best), last_nll = finalNll(false, last);
  ASSERT_EQ(best.epochs.size(), 8u);
  ASSERT_LT(best.best_epoch, 8) << "the toy run must have a best epoch before the last";
  double lowest = INFINITY;
  for (const auto& e : best.epochs) lowest = std::min(lowest, e.validation_loss);
  EXPECT_NEAR(best_nll, lowest, 1e-4 * lowest);
  EXPECT_NEAR(last_nll, last.epochs.back().validation_loss, 1e-4 * last_nll);
  EXPECT_EQ(last.epochs.back().validation_loss, best.epochs.back().validation_loss)
      << "the same training either way; only the weights kept differ";
  EXPECT_GT(last_nll, best_nll);
}

// --best-epoch-window 3: the epoch kept is the middle of the three consecutive epochs with the
// lowest mean validation loss (two at either end), found here from the report's own losses;
// the kept model's NLL is that epoch's loss. Window 1 is the lowest loss itself.
TEST(TerrainClassifier, BestEpochWindowKeepsTheMiddleOfTheLowestMeanLoss) {
  // Few validation windows, one mislabelled, and a high rate: a curve whose lowest epoch and
  // lowest three-epoch mean can part.
  auto validation = toyBatch(12, 3, 64, 5);
  validation.labels[0] = 1 - validation.labels[0];
  TrainOptions o;
  o.epochs = 12;
  o.learning_rate = 5e-2;
  o.cosine_schedule = false;
  o.fit_temperature = false;
  const auto trained = [&](int window, TrainReport& report) {
    o.best_epoch_window = window;
    return trainedNll(toyBatch(128, 3, 64, 4), validation, o, report);
  };
  // The middle of the lowest three-epoch mean of a run's losses, and its lowest epoch.
  const auto choices = [](const TrainReport& r) {
    const int n = static_cast<int>(r.epochs.size());
    int middle = 0, lowest = 1;
    double best_mean = INFINITY;
    for (int c = 1; c <= n; ++c) {
      const int from = std::max(1, c - 1), to = std::min(n, c + 1);
      double sum = 0;
      for (int e = from; e <= to; ++e) sum += r.epochs[e - 1].validation_loss;
      if (sum / (to - from + 1) < best_mean) best_mean = sum / (to - from + 1), middle = c;
      if (r.epochs[c - 1].validation_loss < r.epochs[lowest - 1].validation_loss) lowest = c;
    }
    return std::pair{middle, lowest};
  };
  // A seed whose run has its lowest epoch away from its smoothed curve's.
  TrainReport one, three;
  std::pair<int, int> chosen{0, 0};
  for (o.seed = 3; o.seed < 12; ++o.seed) {
    trained(1, one);
    chosen = choices(one);
    if (chosen.first != chosen.second) break;
  }
  ASSERT_NE(chosen.first, chosen.second) << "no toy run with a noisy enough curve";
  EXPECT_EQ(one.best_epoch, chosen.second);
  const double three_nll = trained(3, three);
  EXPECT_EQ(three.best_epoch, chosen.first);
  EXPECT_NEAR(three_nll, three.epochs[chosen.first - 1].validation_loss, 1e-4 * three_nll);
  ASSERT_EQ(three.epochs.size(), one.epochs.size());
  for (std::size_t e = 0; e < one.epochs.size(); ++e)
    EXPECT_EQ(three.epochs[e].validation_loss, one.epochs[e].validation_loss) << "epoch " << e;

  for (int window : {0, 2}) {
    o.best_epoch_window = window;
    auto model = TerrainClassifier::create(tinySpec("none"), 3, 64, 2, 3);
    ASSERT_TRUE(model.ok());
    const auto refused = model->train(toyBatch(128, 3, 64, 4), validation, o);
    ASSERT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument) << window;
    EXPECT_THAT(std::string(refused.status().message()), ::testing::HasSubstr("best_epoch_window"));
  }
}

// --average-epochs N: the weights kept are the mean of the last N epochs', with BatchNorm's
// statistics recomputed for them. Deterministic passes and no temperature, so the kept model's
// validation NLL is the one the report gives for the average; the training itself (every
// epoch's validation loss) is the same whatever N.
TEST(TerrainClassifier, AveragesTheLastEpochsWeightsAndRecomputesBatchNorm) {
  auto validation = toyBatch(32, 3, 64, 5);
  for (int i = 0; i < 8; ++i) validation.labels[i] = 1 - validation.labels[i];
  // The training windows one class after the other, as a dataset's lie in recording order:
  // statistics gathered over consecutive windows would miss the variance between the classes.
  const auto mixed = toyBatch(1024, 3, 64, 4);
  WindowBatch train = mixed;
  train.labels.clear();
  train.data.clear();
  for (int label : {0, 1}) {
    for (int i = 0; i < mixed.count; ++i) {
      if (mixed.labels[i] != label) continue;
      train.labels.push_back(label);
      const float* w = mixed.window_data(i);
      train.data.insert(train.data.end(), w, w + mixed.channels * mixed.window);
    }
  }
  // Levels far from 0 and spreads far from 1 at every layer: BatchNorm's reset statistics, or
  // another weight's, would show in the loss.
  for (float& v : train.data) v = 4 * v + 3;
  for (float& v : validation.data) v = 4 * v + 3;
  TrainOptions o;
  o.epochs = 8;
  o.learning_rate = 1e-2;
  o.seed = 3;
  o.fit_temperature = false;
  const auto trained = [&](int average, TrainReport& report) {
    o.average_last_epochs = average;
    return trainedNll(train, validation, o, report);
  };
  TrainReport plain, one, three, all, beyond;
  trained(0, plain);
  const double one_nll = trained(1, one), three_nll = trained(3, three);
  const double all_nll = trained(8, all), beyond_nll = trained(100, beyond);
  EXPECT_EQ(plain.averaged_epochs, 0);
  EXPECT_TRUE(std::isnan(plain.averaged_validation_loss));
  EXPECT_EQ(one.averaged_epochs, 1);
  EXPECT_EQ(three.averaged_epochs, 3);
  EXPECT_EQ(all.averaged_epochs, 8);
  EXPECT_EQ(beyond.averaged_epochs, 8) << "more than were run: all of them";
  for (const auto* r : {&one, &three, &all, &beyond}) {
    ASSERT_EQ(r->epochs.size(), plain.epochs.size());
    for (std::size_t e = 0; e < r->epochs.size(); ++e)
      EXPECT_EQ(r->epochs[e].validation_loss, plain.epochs[e].validation_loss) << "epoch " << e;
  }
  EXPECT_NEAR(one_nll, one.averaged_validation_loss, 1e-4 * one_nll);
  EXPECT_NEAR(three_nll, three.averaged_validation_loss, 1e-4 * three_nll);
  EXPECT_EQ(all_nll, beyond_nll);
  // One epoch's mean is the last epoch's weights: only the recomputed statistics differ from
  // the last epoch's running ones, and they describe the same weights.
  const double last = plain.epochs.back().validation_loss;
  EXPECT_NEAR(one_nll, last, 0.1 * last);
  EXPECT_NE(three_nll, one_nll);
  EXPECT_NE(all_nll, three_nll);

  // --precise-bn alone: the same recomputation for the epoch kept. For the last epoch it is
  // averaging over one epoch; for the best it changes only that epoch's statistics.
  o.precise_batch_norm = true;
  o.keep_best_epoch = false;
  TrainReport precise_last, precise_best;
  EXPECT_EQ(trained(0, precise_last), one_nll);
  EXPECT_EQ(precise_last.averaged_epochs, 0);
  o.keep_best_epoch = true;
  const double precise_best_nll = trained(0, precise_best);
  const auto best = std::min_element(plain.epochs.begin(), plain.epochs.end(),
                                     [](const EpochReport& a, const EpochReport& b) {
                                       return a.validation_loss < b.validation_loss;
                                     });
  EXPECT_EQ(precise_best.best_epoch, best - plain.epochs.begin() + 1);
  EXPECT_NE(precise_best_nll, best->validation_loss);
  EXPECT_NEAR(precise_best_nll, best->validation_loss, 0.3 * best->validation_loss);
  o.precise_batch_norm = false;

  o.average_last_epochs = -1;
  auto model = TerrainClassifier::create(tinySpec("none"), 3, 64, 2, 3);
  ASSERT_TRUE(model.ok());
  const auto refused = model->train(train, validation, o);
  ASSERT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(refused.status().message()), ::testing::HasSubstr("average_last_epochs"));
}

// The temperature's prior weighs the validation NLL by split units, not windows: the same
// error-free validation windows drawn from two units hold T near 1, while as 32 units of their
// own they let the fit sharpen as far as without a prior.
TEST(TerrainClassifier, TemperaturePriorCountsValidationUnits) {
  TrainOptions o = shortTraining();
  const auto fitted = [&](const WindowBatch& validation, double sigma) {
    auto model = TerrainClassifier::create(tinySpec("mc-dropout"), 3, 64, 2, 3);
    EXPECT_TRUE(model.ok());
    o.temperature_prior_sigma = sigma;
    auto report = model->train(toyBatch(128, 3, 64, 4), validation, o);
    EXPECT_TRUE(report.ok()) << report.status();
    return *report;
  };
  auto two_units = toyBatch(32, 3, 64, 5);
  for (int i = 0; i < two_units.count; ++i) two_units.units.push_back(i < 16 ? 7 : 9);
  EXPECT_EQ(distinctUnits(two_units), 2);
  const auto held = fitted(two_units, 2.0);
  EXPECT_FALSE(held.temperature_at_lower_bound);
  EXPECT_GT(held.temperature, 0.3) << "the prior at 2 units";
  EXPECT_LE(held.temperature, 1.0) << "the NLL still pulls towards sharper passes";

  auto own_units = two_units;
  for (int i = 0; i < own_units.count; ++i) own_units.units[i] = i;
  const auto free = fitted(own_units, 2.0), plain = fitted(own_units, 0.0);
  EXPECT_LT(free.temperature, held.temperature);
  EXPECT_TRUE(plain.temperature_at_lower_bound);
  // Units unknown: one per window.
  EXPECT_EQ(distinctUnits(toyBatch(32, 3, 64, 5)), 32);
}

TEST(TerrainClassifier, AugmentationPerturbsTrainingReproduciblyAndStillLearns) {
  TrainOptions o = shortTraining();
  const auto train = toyBatch(128, 3, 64, 4), val = toyBatch(32, 3, 64, 5);
  const auto losses = [&](double augment, double noise = -1) {
    auto model = TerrainClassifier::create(tinySpec("mc-dropout"), 3, 64, 2, 3);
    EXPECT_TRUE(model.ok());
    TrainOptions with = o;
    with.augment = augment;
    with.augment_noise = noise;
    auto report = model->train(train, val, with);
    EXPECT_TRUE(report.ok()) << report.status();
    std::vector<double> out;
    for (const auto& e : report->epochs) out.push_back(e.train_loss);
    auto p = model->predict(toyBatch(64, 3, 64, 6));
    int right = 0;
    for (int i = 0; i < 64; ++i) right += p->predictedClass(i) == toyBatch(64, 3, 64, 6).labels[i];
    out.push_back(right);
    return out;
  };
  const auto plain = losses(0), augmented = losses(0.2), again = losses(0.2);
  EXPECT_NE(plain, augmented) << "the batches were perturbed";
  EXPECT_EQ(augmented, again) << "from the training seed: reproducible";
  EXPECT_GT(augmented.back(), 56) << "accuracy on the separable toy problem";
  // The noise's spread on its own: a/2 is the default's, and 0 leaves gains and offsets alone
  // (the same draws, so only the noise differs).
  EXPECT_EQ(losses(0.2, 0.1), augmented) << "--augment-noise 0.1 is --augment 0.2's own";
  const auto offsets_only = losses(0.2, 0);
  EXPECT_NE(offsets_only, augmented) << "no noise is another perturbation";
  EXPECT_NE(offsets_only, plain) << "gains and offsets remain";
  EXPECT_GT(offsets_only.back(), 56);
}

// "measured" offsets: each channel's spread is its own (withinClassLevelSpread of the training
// windows), reported, and drawn even at augment 0; an unknown source is refused by name.
TEST(TerrainClassifier, MeasuredOffsetsUseEachChannelsOwnSpread) {
  TrainOptions o = shortTraining();
  const auto train = toyBatch(128, 3, 64, 4), val = toyBatch(32, 3, 64, 5);
  const auto test = toyBatch(64, 3, 64, 6);
  const auto trained = [&](const std::string& offsets) {
    auto model = TerrainClassifier::create(tinySpec("mc-dropout"), 3, 64, 2, 3);
    EXPECT_TRUE(model.ok());
    TrainOptions with = o;
    with.augment_offsets = offsets;
    auto report = model->train(train, val, with);
    EXPECT_TRUE(report.ok()) << report.status();
    auto p = model->predict(test);
    int right = 0;
    for (int i = 0; i < test.count; ++i) right += p->predictedClass(i) == test.labels[i];
    return std::make_pair(*report, right);
  };
  const auto [plain, plain_right] = trained("uniform");
  const auto [measured, measured_right] = trained("measured");
  EXPECT_TRUE(plain.augment_offset_spread.empty()) << "augment 0, uniform: no augmentation";
  const auto expected = withinClassLevelSpread(train);
  ASSERT_EQ(measured.augment_offset_spread.size(), 3u);
  for (int c = 0; c < 3; ++c) {
    EXPECT_NEAR(measured.augment_offset_spread[c], expected[c], 1e-6);
    EXPECT_GT(expected[c], 0.0) << "the toy windows' levels vary within a class";
  }
  EXPECT_NE(measured.epochs.front().train_loss, plain.epochs.front().train_loss)
      << "the batches were shifted";
  EXPECT_GT(measured_right, 56) << "accuracy on the separable toy problem";

  auto model = TerrainClassifier::create(tinySpec("mc-dropout"), 3, 64, 2, 3);
  ASSERT_TRUE(model.ok());
  TrainOptions wrong = o;
  wrong.augment_offsets = "per-channel";
  const auto refused = model->train(train, val, wrong);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("augment_offsets"), std::string::npos);
}

// --member-offset-scales: each ensemble member trains with its own multiple of the measured
// spread. A member at 0 trains exactly as with no offsets, and one at 1 exactly as when every
// member's scale is 1 (each member draws from its own seed).
TEST(TerrainClassifier, EachMemberTrainsWithItsOwnOffsetScale) {
  const auto train = toyBatch(128, 3, 64, 4), val = toyBatch(32, 3, 64, 5);
  ModelSpec spec = tinySpec("ensemble");
  spec.ensemble_members = 3;
  spec.member_uq = "mc-dropout";
  const auto losses = [&](double scale, std::vector<double> members) {
    auto model = TerrainClassifier::create(spec, 3, 64, 2, 3);
    EXPECT_TRUE(model.ok()) << model.status();
    TrainOptions o = shortTraining();
    o.epochs = 2;
    o.augment_offsets = "measured";
    o.augment_offset_scale = scale;
    o.member_offset_scales = std::move(members);
    auto report = model->train(train, val, o);
    EXPECT_TRUE(report.ok()) << report.status();
    std::vector<double> per_member(3, 0);
    for (const auto& e : report->epochs) per_member[e.member] += e.train_loss;
    return per_member;
  };
  const auto none = losses(0, {}), all = losses(1, {}), mixed = losses(0.5, {0, 0, 1});
  EXPECT_DOUBLE_EQ(mixed[0], none[0]);
  EXPECT_DOUBLE_EQ(mixed[1], none[1]);
  EXPECT_DOUBLE_EQ(mixed[2], all[2]);
  EXPECT_NE(mixed[2], none[2]) << "member 2's batches were shifted";

  auto model = TerrainClassifier::create(spec, 3, 64, 2, 3);
  ASSERT_TRUE(model.ok());
  const auto refusal = [&](std::string offsets, std::vector<double> scales) {
    TrainOptions o = shortTraining();
    o.augment_offsets = std::move(offsets);
    o.member_offset_scales = std::move(scales);
    const auto r = model->train(train, val, o);
    EXPECT_EQ(r.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(r.status().message());
  };
  EXPECT_THAT(refusal("measured", {0, 1}), ::testing::HasSubstr("one per member (3), got 2"));
  EXPECT_THAT(refusal("measured", {0, 1, 11}),
              ::testing::HasSubstr("member_offset_scales[2]: 11 is outside [0, 10]"));
  EXPECT_THAT(refusal("uniform", {0, 0, 1}),
              ::testing::HasSubstr("augment_offsets must be measured"));
}

// Each trainer (and BF16 products where the CPU has them) learns the toy signal into the
// modules themselves, which predict, save and the fast path read; options that cannot run are
// refused, naming the field.
TEST(TerrainClassifier, EveryTrainerLearnsAndImpossibleTrainerOptionsAreNamed) {
  const auto train = toyBatch(128, 3, 64, 4), val = toyBatch(32, 3, 64, 5);
  const auto test = toyBatch(64, 3, 64, 6);
  for (const auto& [trainer, precision] : std::vector<std::pair<std::string, std::string>>{
           {"libtorch", "fp32"}, {"native", "fp32"}, {"native", "bf16"}}) {
    if (precision == "bf16" && !bf16TrainingSupported()) continue;
    SCOPED_TRACE(trainer + " " + precision);
    auto model = TerrainClassifier::create(tinySpec("mc-dropout"), 3, 64, 2, 3);
    ASSERT_TRUE(model.ok());
    TrainOptions o;
    o.epochs = 6;
    o.learning_rate = 1e-2;
    o.trainer = trainer, o.training_precision = precision;
    auto report = model->train(train, val, o);
    ASSERT_TRUE(report.ok()) << report.status();
    EXPECT_LT(report->epochs.back().train_loss, 0.7 * report->epochs.front().train_loss);
    auto p = model->predict(test);
    ASSERT_TRUE(p.ok());
    int right = 0;
    for (int i = 0; i < test.count; ++i) right += p->predictedClass(i) == test.labels[i];
    EXPECT_GT(right, 56) << "accuracy on a separable toy problem";
  }
  const auto refusal = [&](const std::string& uq, const std::string& trainer,
                           const std::string& precision) {
    auto model = TerrainClassifier::create(tinySpec(uq), 3, 64, 2, 3);
    EXPECT_TRUE(model.ok());
    TrainOptions o;
    o.epochs = 1;
    o.trainer = trainer, o.training_precision = precision;
    auto report = model->train(train, val, o);
    EXPECT_FALSE(report.ok());
    EXPECT_EQ(report.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(report.status().message());
  };
  EXPECT_THAT(refusal("mc-dropout", "fast", "fp32"), ::testing::HasSubstr("trainer"));
  EXPECT_THAT(refusal("flipout", "native", "fp32"), ::testing::HasSubstr("trainer native"));
  EXPECT_THAT(refusal("mc-dropout", "libtorch", "bf16"),
              ::testing::HasSubstr("training_precision bf16"));
  EXPECT_THAT(refusal("mc-dropout", "native", "fp16"), ::testing::HasSubstr("training_precision"));
}

// The native trainer runs an ensemble's members at once, one per thread: the outcome must be
// the one-after-the-other one, epoch by epoch and prediction by prediction.
TEST(TerrainClassifier, EnsembleMembersTrainedAtOnceEqualOneAfterTheOther) {
  const auto train = toyBatch(96, 3, 64, 4), val = toyBatch(32, 3, 64, 5);
  const auto test = toyBatch(16, 3, 64, 6);
  const auto run = [&](int threads) {
    ModelSpec spec = tinySpec("ensemble");
    spec.ensemble_members = 3;
    auto model = TerrainClassifier::create(spec, 3, 64, 2, 3);
    EXPECT_TRUE(model.ok());
    TrainOptions o;
    o.epochs = 3;
    o.threads = threads;
    auto report = model->train(train, val, o);
    EXPECT_TRUE(report.ok()) << report.status();
    std::vector<double> out;
    for (const auto& e : report->epochs) {
      out.push_back(e.member), out.push_back(e.train_loss), out.push_back(e.validation_loss);
    }
    model->seedInference(9);
    auto p = model->predict(test);
    EXPECT_TRUE(p.ok());
    for (int i = 0; i < test.count; ++i) out.push_back(p->mean_probabilities(i, 1));
    EXPECT_EQ(report->trainer, "native");
    return out;
  };
  const auto one_by_one = run(1), at_once = run(3);
  ASSERT_EQ(one_by_one.size(), at_once.size());
  EXPECT_EQ(one_by_one, at_once);
}

// tinySpec's network as a two-member ensemble, on 3 channels x 64 samples and 2 classes.
absl::StatusOr<TerrainClassifier> twoMemberEnsemble() {
  auto spec = tinySpec("ensemble");
  spec.ensemble_members = 2;
  return TerrainClassifier::create(spec, 3, 64, 2, 3);
}

// `model` trained with `o` on 64 toy windows, validated on 16 (3 channels x 64 samples).
absl::StatusOr<TrainReport> trainOnToys(TerrainClassifier& model, const TrainOptions& o) {
  return model.train(toyBatch(64, 3, 64, 4), toyBatch(16, 3, 64, 5), o);
}

TEST(TerrainClassifier, CosineScheduleAnnealsTheLearningRatePerMember) {
  auto model = twoMemberEnsemble();
  ASSERT_TRUE(model.ok()) << model.status();
  TrainOptions o;
  o.epochs = 5;
  o.patience = 5;
  o.learning_rate = 4e-3;
  o.cosine_schedule = true;
  auto report = trainOnToys(*model, o);
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->epochs.size(), 10u);
  for (int member = 0; member < 2; ++member) {
    const auto* e = &report->epochs[static_cast<std::size_t>(member) * 5];
    EXPECT_DOUBLE_EQ(e[0].learning_rate, 4e-3) << "member " << member;
    EXPECT_NEAR(e[2].learning_rate, (4e-3 + 4e-5) / 2, 1e-12);  // half-way: the mean
    EXPECT_NEAR(e[4].learning_rate, 4e-5, 1e-12);
    for (int i = 1; i < 5; ++i) EXPECT_LT(e[i].learning_rate, e[i - 1].learning_rate);
  }
  o.cosine_schedule = false;
  auto constant = trainOnToys(*model, o);
  ASSERT_TRUE(constant.ok());
  for (const auto& e : constant->epochs) EXPECT_DOUBLE_EQ(e.learning_rate, 4e-3);
}

// A retraining stopped at a run's best epoch follows that run's schedule, not one of its own.
TEST(TerrainClassifier, AScheduleLongerThanTheEpochsIsFollowedUpToTheLastEpochRun) {
  auto model = TerrainClassifier::create(tinySpec("none"), 3, 64, 2, 3);
  ASSERT_TRUE(model.ok()) << model.status();
  TrainOptions o;
  o.epochs = 3;
  o.patience = 3;
  o.learning_rate = 4e-3;
  o.schedule_epochs = 5;
  auto report = trainOnToys(*model, o);
  ASSERT_TRUE(report.ok()) << report.status();
  ASSERT_EQ(report->epochs.size(), 3u);
  EXPECT_DOUBLE_EQ(report->epochs[0].learning_rate, 4e-3);
  // Epoch 3 of 5 is half-way through the 5-epoch schedule; a 3-epoch one would end at 4e-5.
  EXPECT_NEAR(report->epochs[2].learning_rate, (4e-3 + 4e-5) / 2, 1e-12);
  o.schedule_epochs = 2;
  const auto shorter = trainOnToys(*model, o);
  EXPECT_EQ(shorter.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(shorter.status().message()), ::testing::HasSubstr("schedule_epochs"));
}

// A retraining repeats each ensemble member's own best epoch.
TEST(TerrainClassifier, EachMemberRunsItsOwnEpochsAndReportsItsBestEpoch) {
  auto model = twoMemberEnsemble();
  ASSERT_TRUE(model.ok()) << model.status();
  TrainOptions o;
  o.epochs = 4;
  o.patience = 4;
  o.member_epochs = {2, 4};
  auto report = trainOnToys(*model, o);
  ASSERT_TRUE(report.ok()) << report.status();
  int first = 0, second = 0;
  for (const auto& e : report->epochs) ++(e.member == 0 ? first : second);
  EXPECT_EQ(first, 2);
  EXPECT_EQ(second, 4);
  ASSERT_EQ(report->member_best_epochs.size(), 2u);
  EXPECT_LE(report->member_best_epochs[0], 2);
  EXPECT_EQ(report->member_best_epochs[1], report->best_epoch) << "best_epoch is the last's";
  for (const auto& bad : std::vector<std::vector<int>>{{2}, {0, 4}, {2, 5}}) {
    o.member_epochs = bad;
    const auto refused = trainOnToys(*model, o);
    EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_THAT(std::string(refused.status().message()), ::testing::HasSubstr("member_epochs"));
  }
}

TEST(TerrainClassifier, RejectsBadSpecsAndShapes) {
  auto spec = tinySpec("mc-dropout");
  spec.uq_method = "magic";
  EXPECT_EQ(TerrainClassifier::create(spec, 3, 64, 2, 1).status().code(),
            absl::StatusCode::kInvalidArgument);
  auto model = TerrainClassifier::create(tinySpec("none"), 3, 64, 2, 1);
  ASSERT_TRUE(model.ok());
  EXPECT_EQ(model->predict(toyBatch(2, 4, 64, 1)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(ModelBundle, RoundTripsAndGivesIdenticalDeterministicOutputs) {
  const auto dir = std::filesystem::temp_directory_path() / "regolith_bundle_test";
  std::filesystem::remove_all(dir);
  auto model = TerrainClassifier::create(tinySpec("none"), 3, 64, 2, 9);
  ASSERT_TRUE(model.ok());
  BundleInfo info;
  info.model_id = "toy";
  info.spec = tinySpec("none");
  info.class_names = {"rock", "sand"};
  info.input_channels = {"wx", "wy", "wz"};
  info.windows = {64, 16};
  info.normalizer = Normalizer({0.5f, 0, 0}, {2, 1, 1});
  info.provenance.test.accuracy = 0.5;
  info.provenance.split.by = SplitBy::kRecording;
  const auto train = toyBatch(40, 3, 64, 5);
  const auto validation = toyBatch(20, 3, 64, 6);
  std::vector<double> entropy;
  for (int i = 0; i < validation.count; ++i) entropy.push_back(0.01 * i);
  auto train_features = model->features(train.data.data(), train.count);
  auto validation_features = model->features(validation.data.data(), validation.count);
  ASSERT_TRUE(train_features.ok() && validation_features.ok());
  EXPECT_EQ(train_features->rows(), 40);
  const std::vector<std::int32_t> predicted(20, 0);  // every validation window as class 0
  auto novelty = NoveltyModel::fit(train, validation, entropy, 2, 0.1, &*train_features,
                                   &*validation_features, &predicted);
  ASSERT_TRUE(novelty.ok()) << novelty.status();
  info.novelty = *novelty;
  ModelBundle bundle(info, std::move(*model));
  ASSERT_TRUE(bundle.save(dir.string()).ok());
  auto loaded = ModelBundle::load(dir.string());
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ASSERT_TRUE(loaded->info().novelty.has_value());
  ASSERT_TRUE(loaded->info().novelty->density.has_value());
  ASSERT_TRUE(loaded->info().novelty->feature_density.has_value());
  EXPECT_EQ(loaded->info().novelty->feature_density->dims(), train_features->cols());
  ASSERT_TRUE(loaded->info().novelty->waveform.has_value());
  EXPECT_EQ(loaded->info().novelty->waveform->patch(), novelty->waveform->patch());
  ASSERT_EQ(loaded->info().novelty->waveform_scores.knots().size(), 101u);
  // Per predicted class: class 0 has all 20 validation windows (enough), class 1 none.
  const auto& per_class = loaded->info().novelty->waveform_class_scores;
  ASSERT_EQ(per_class.size(), 2u);
  ASSERT_FALSE(per_class[0].empty());
  EXPECT_NEAR(per_class[0].knots()[50], novelty->waveform_class_scores[0].knots()[50], 1e-6);
  EXPECT_TRUE(per_class[1].empty());
  EXPECT_NEAR(loaded->info().novelty->waveform_scores.knots()[50],
              novelty->waveform_scores.knots()[50], 1e-6);
  EXPECT_NEAR(loaded->info().novelty->threshold, novelty->threshold, 1e-9);
  EXPECT_EQ(loaded->info().input_channels, info.input_channels);
  EXPECT_EQ(loaded->info().normalizer.mean(), info.normalizer.mean());
  EXPECT_DOUBLE_EQ(loaded->info().provenance.test.accuracy, 0.5);
  EXPECT_EQ(loaded->info().provenance.split.by, SplitBy::kRecording);
  const auto batch = toyBatch(3, 3, 64, 7);
  auto a = bundle.predictRaw(batch.data.data(), 3);
  auto b = loaded->predictRaw(batch.data.data(), 3);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE(a->mean_probabilities.isApprox(b->mean_probabilities, 1e-6f));
  ASSERT_EQ(a->novelty_score.size(), 3);
  EXPECT_TRUE(a->novelty_score.isApprox(b->novelty_score, 1e-5f));

  // A feature density over another network's features is refused at load time, naming it.
  {
    FeatureMatrix other(4, 3);
    other << 0, 0, 0, 1, 1, 1, 5, 5, 6, 6, 5, 5;
    auto wrong = FeatureDensity::fit(other, {0, 0, 1, 1}, 2);
    ASSERT_TRUE(wrong.ok()) << wrong.status();
    std::filesystem::rename(dir / "feature_density.txt", dir / "kept.txt");
    ASSERT_TRUE(wrong->save((dir / "feature_density.txt").string()).ok());
    auto mismatched = ModelBundle::load(dir.string());
    EXPECT_EQ(mismatched.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(mismatched.status().message().find("feature_density.txt"), std::string::npos);
    std::filesystem::rename(dir / "kept.txt", dir / "feature_density.txt");
  }

  // The false-alarm share round-trips; a bundle without one (before session 27) reads as the
  // 5 % every bundle was fitted at then, and a share outside (0, 1) is refused naming the key.
  EXPECT_DOUBLE_EQ(loaded->info().novelty->false_alarm, 0.1);
  ASSERT_EQ(loaded->info().novelty->statistic_scores.knots().size(), 101u);
  EXPECT_NEAR(loaded->info().novelty->statistic_scores.knots()[95],
              novelty->statistic_scores.knots()[95], 1e-9);
  {
    std::stringstream text;
    text << std::ifstream(dir / "bundle.yaml").rdbuf();
    const std::string yaml = text.str();
    const auto at = yaml.find("false_alarm: 0.1");  // 0.1 as the emitter spells it, to the line end
    ASSERT_NE(at, std::string::npos) << yaml;
    const auto length = yaml.find('\n', at) - at;
    const auto rewrite = [&](const std::string& with) {
      std::string changed = yaml;
      changed.replace(at, length, with);
      std::ofstream(dir / "bundle.yaml") << changed;
      return ModelBundle::load(dir.string());
    };
    auto older = rewrite("");
    ASSERT_TRUE(older.ok()) << older.status();
    EXPECT_DOUBLE_EQ(older->info().novelty->false_alarm, 0.05);
    ASSERT_TRUE(older->setNoveltyFalseAlarm(0.2).ok());  // its quantiles are still there
    EXPECT_DOUBLE_EQ(older->info().novelty->false_alarm, 0.2);
    for (const char* bad : {"false_alarm: 0", "false_alarm: 1.5", "false_alarm: .nan"}) {
      auto refused = rewrite(bad);
      EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument) << bad;
      EXPECT_NE(refused.status().message().find("novelty.false_alarm"), std::string::npos)
          << refused.status();
    }
    std::ofstream(dir / "bundle.yaml") << yaml;
  }

  // The combination rule round-trips; a bundle without one (before session 23) reads as the
  // largest share it was fitted with, and an unknown rule is refused naming the key.
  EXPECT_EQ(loaded->info().novelty->combination, NoveltyCombination::kFisher);
  {
    std::stringstream text;
    text << std::ifstream(dir / "bundle.yaml").rdbuf();
    const std::string yaml = text.str();
    const auto at = yaml.find("combine: fisher");
    ASSERT_NE(at, std::string::npos) << yaml;
    const auto rewrite = [&](const std::string& with) {
      std::string changed = yaml;
      changed.replace(at, std::string("combine: fisher").size(), with);
      std::ofstream(dir / "bundle.yaml") << changed;
      return ModelBundle::load(dir.string());
    };
    auto older = rewrite("");
    ASSERT_TRUE(older.ok()) << older.status();
    EXPECT_EQ(older->info().novelty->combination, NoveltyCombination::kLargestShare);
    auto wrong_count = rewrite("combine: fisher\n  waveform_class_quantiles: [[0, 1]]");
    EXPECT_EQ(wrong_count.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(wrong_count.status().message().find("1 lists for 2 classes"), std::string::npos)
        << wrong_count.status();
    auto unknown = rewrite("combine: average");
    EXPECT_EQ(unknown.status().code(), absl::StatusCode::kInvalidArgument);
    EXPECT_NE(unknown.status().message().find("novelty.combine"), std::string::npos);
    std::ofstream(dir / "bundle.yaml") << yaml;
  }

  // A missing density file is an error at load time that names it.
  std::filesystem::rename(dir / "density.txt", dir / "moved.txt");
  auto no_density = ModelBundle::load(dir.string());
  EXPECT_EQ(no_density.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(no_density.status().message().find("density.txt"), std::string::npos);
  std::filesystem::rename(dir / "moved.txt", dir / "density.txt");

  // A missing weights file is an error at load time that names the file.
  std::filesystem::remove(dir / "weights.pt");
  auto broken = ModelBundle::load(dir.string());
  EXPECT_EQ(broken.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(broken.status().message().find("weights.pt"), std::string::npos);
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace regolith::classifier

namespace regolith::classifier {
namespace {

// Real data: the Vulpi recordings (shared/data/vulpi), IMU + wheels on a 50 Hz clock,
// 1.7-s windows every 0.1 s, 5-s blocks. A small, fast model must be clearly above chance
// (the majority class is 38 % of the windows).
TEST(VulpiAccuracy, SmallCnnIsClearlyAboveChance) {
  auto spec = DatasetSpec::load(std::string(REGOLITH_SOURCE_DIR) + "/data/specs/vulpi.yaml");
  ASSERT_TRUE(spec.ok()) << spec.status();
  auto dataset = loadDataset(*spec);
  ASSERT_TRUE(dataset.ok()) << dataset.status();
  DatasetOptions d;
  d.class_names = dataset->class_names;
  d.input_channels = *spec->inputChannels("fused");
  d.rate_hz = spec->rate_hz;
  d.windows = {85, 5};
  d.split.block_seconds = 5;
  auto parts = prepareDataset(dataset->recordings, d);
  ASSERT_TRUE(parts.ok()) << parts.status();
  ModelSpec m;
  m.filters = {16, 16};
  m.kernels = {5, 3};
  m.pool = 2;
  auto model = TerrainClassifier::create(m, static_cast<int>(d.input_channels.size()), 85, 4, 1);
  ASSERT_TRUE(model.ok());
  TrainOptions o;
  o.epochs = 6;
  o.seed = 1;
  ASSERT_TRUE(model->train(parts->train, parts->validation, o).ok());
  auto p = model->predict(parts->test);
  ASSERT_TRUE(p.ok());
  const auto metrics = computeMetrics(*p, parts->test.labels, 4);
  EXPECT_GT(metrics.accuracy, 0.7) << "Vulpi test accuracy";
}

}  // namespace
}  // namespace regolith::classifier

namespace regolith::classifier {
namespace {

// Every architecture x every uncertainty method: builds, learns, round-trips, and its passes
// behave as the method says.
class ModelZoo : public ::testing::TestWithParam<std::tuple<std::string, std::string>> {
 protected:
  static ModelSpec spec() {
    ModelSpec s;
    s.architecture = std::get<0>(GetParam());
    s.uq_method = std::get<1>(GetParam());
    s.filters = {8, 8};
    s.kernels = {5, 3};
    s.pool = 2;
    s.lstm_units = {8};
    s.dropout = 0.3f;
    s.mc_samples = 6;
    s.ensemble_members = 2;
    return s;
  }
  static constexpr int kChannels = 3, kWindow = 32;
};

TEST_P(ModelZoo, TrainsRoundTripsAndSamplesAsItsMethodSays) {
  auto model = TerrainClassifier::create(spec(), kChannels, kWindow, 2, 11);
  ASSERT_TRUE(model.ok()) << model.status();
  TrainOptions o;
  o.epochs = 4;
  o.patience = 10;
  o.batch_size = 16;
  o.learning_rate = 5e-3;
  o.seed = 5;
  auto report =
      model->train(toyBatch(96, kChannels, kWindow, 21), toyBatch(32, kChannels, kWindow, 22), o);
  ASSERT_TRUE(report.ok()) << report.status();
  const int members = spec().uq_method == "ensemble" ? 2 : 1;
  ASSERT_EQ(report->epochs.size(), static_cast<std::size_t>(4 * members));
  EXPECT_LT(report->epochs.back().train_loss, report->epochs[report->epochs.size() - 4].train_loss)
      << "training loss did not go down";
  EXPECT_GT(report->temperature, 0);

  const auto test = toyBatch(8, kChannels, kWindow, 23);
  model->seedInference(99);
  auto p = model->predict(test);
  ASSERT_TRUE(p.ok()) << p.status();
  ASSERT_EQ(p->windows(), 8);
  EXPECT_EQ(p->mc_samples, passesPerPrediction(spec()));
  float spread = 0;
  for (int i = 0; i < 8; ++i) {
    EXPECT_NEAR(p->mean_probabilities.row(i).sum(), 1.0f, 1e-5);
    EXPECT_GE(p->mutual_information[i], 0);
    spread += p->pass_spread[i];
  }
  if (spec().uq_method == "none") {
    EXPECT_EQ(spread, 0) << "deterministic passes differ";
  } else {
    EXPECT_GT(spread, 0) << "stochastic passes are identical";
  }

  // Save and load: with the same inference seed the outputs are identical.
  const auto dir = std::filesystem::temp_directory_path() /
                   ("regolith_zoo_" + std::get<0>(GetParam()) + "_" + std::get<1>(GetParam()));
  std::filesystem::create_directories(dir);
  const auto weights = (dir / "weights.pt").string();
  ASSERT_TRUE(model->save(weights).ok());
  auto loaded = TerrainClassifier::load(weights, model->spec(), kChannels, kWindow, 2);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  EXPECT_FLOAT_EQ(loaded->spec().temperature, model->spec().temperature);
  model->seedInference(7);
  loaded->seedInference(7);
  auto a = model->predict(test);
  auto b = loaded->predict(test);
  ASSERT_TRUE(a.ok() && b.ok());
  EXPECT_TRUE(a->mean_probabilities.isApprox(b->mean_probabilities, 1e-5f));
  EXPECT_TRUE(a->mutual_information.isApprox(b->mutual_information, 1e-4f) ||
              a->mutual_information.norm() < 1e-6f);
  std::filesystem::remove_all(dir);
}

std::string zooName(const ::testing::TestParamInfo<ModelZoo::ParamType>& info) {
  std::string name = std::get<0>(info.param) + "_" + std::get<1>(info.param);
  for (auto& c : name) {
    if (c == '-') c = '_';
  }
  return name;
}

INSTANTIATE_TEST_SUITE_P(
    AllArchitecturesAndMethods, ModelZoo,
    ::testing::Combine(::testing::ValuesIn(std::vector<std::string>(std::begin(kArchitectures),
                                                                    std::end(kArchitectures))),
                       ::testing::ValuesIn(std::vector<std::string>(std::begin(kUqMethods),
                                                                    std::end(kUqMethods)))),
    zooName);

TEST(ModelZoo, SpecErrorsNameTheField) {
  ModelSpec s;
  s.architecture = "transformer";
  auto bad = TerrainClassifier::create(s, 3, 32, 2, 1);
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("architecture"), std::string::npos);
  s.architecture = "lstm";
  s.lstm_units = {8, 8, 8, 8};
  bad = TerrainClassifier::create(s, 3, 32, 2, 1);
  EXPECT_NE(bad.status().message().find("lstm_units"), std::string::npos) << bad.status();
  s.lstm_units = {8};
  s.uq_method = "ensemble";
  s.ensemble_members = 1;
  bad = TerrainClassifier::create(s, 3, 32, 2, 1);
  EXPECT_NE(bad.status().message().find("ensemble_members"), std::string::npos) << bad.status();
}

TEST(ModelZoo, SameSeedGivesTheSameTrainingAndPredictions) {
  ModelSpec s;
  s.architecture = "cnn-lstm";
  s.filters = {8};
  s.kernels = {5};
  s.lstm_units = {8};
  TrainOptions o;
  o.epochs = 2;
  o.seed = 3;
  const auto train = toyBatch(64, 3, 32, 1), val = toyBatch(16, 3, 32, 2),
             test = toyBatch(8, 3, 32, 3);
  std::vector<float> first;
  for (int run = 0; run < 2; ++run) {
    auto m = TerrainClassifier::create(s, 3, 32, 2, 17);
    ASSERT_TRUE(m.ok());
    auto r = m->train(train, val, o);
    ASSERT_TRUE(r.ok());
    m->seedInference(5);
    auto p = m->predict(test);
    ASSERT_TRUE(p.ok());
    std::vector<float> probs(p->mean_probabilities.data(),
                             p->mean_probabilities.data() + p->mean_probabilities.size());
    if (run == 0)
      first = probs;
    else
      EXPECT_EQ(probs, first);
  }
}

// The spec as a bundle writes it, read back.
absl::StatusOr<ModelSpec> roundTrip(const ModelSpec& spec) {
  YAML::Emitter out;
  writeModelSpec(out, spec);
  return readModelSpec(YAML::Load(out.c_str()), "bundle.yaml");
}

TEST(ModelZoo, HeadAndDropoutPlacementAreCheckedAndOlderBundlesKeepThePapersLayout) {
  ModelSpec s;
  EXPECT_EQ(s.head, "gap");
  EXPECT_EQ(s.dropout_at, "block");
  s.head = "attention";
  auto bad = validateModelSpec(s, 3, 32, 2);
  EXPECT_EQ(bad.code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.message()), ::testing::HasSubstr("head 'attention'"));
  s.head = "gap";
  s.dropout_at = "everywhere";
  EXPECT_THAT(std::string(validateModelSpec(s, 3, 32, 2).message()),
              ::testing::HasSubstr("dropout_at 'everywhere'"));

  // Written and read back as is; a bundle without the keys predates them: the paper's layout.
  s.dropout_at = "block";
  auto back = roundTrip(s);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->head, "gap");
  EXPECT_EQ(back->dropout_at, "block");
  auto legacy = readModelSpec(YAML::Load("{architecture: cnn, uq_method: mc-dropout}"), "old.yaml");
  ASSERT_TRUE(legacy.ok());
  EXPECT_EQ(legacy->head, "flatten");
  EXPECT_EQ(legacy->dropout_at, "conv");
  EXPECT_EQ(legacy->inference_precision, "fp32");
}

TEST(ModelZoo, InferencePrecisionIsKeptAndChecked) {
  ModelSpec s;
  s.inference_precision = "int16";
  auto back = roundTrip(s);
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->inference_precision, "int16");
  auto bad = readModelSpec(
      YAML::Load("{architecture: cnn, uq_method: none, inference_precision: int4}"), "b.yaml");
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(bad.status().message()),
              ::testing::HasSubstr("b.yaml: key 'model.inference_precision': 'int4'"));
  s.inference_precision = "bf16";
  EXPECT_EQ(roundTrip(s)->inference_precision, "bf16");
  s.inference_precision = "fp16";
  EXPECT_THAT(std::string(validateModelSpec(s, 3, 32, 2).message()),
              ::testing::HasSubstr("inference precision 'fp16'"));
  s.inference_precision = "fp32";
  auto model = TerrainClassifier::create(s, 3, 32, 2, 1);
  ASSERT_TRUE(model.ok());
  EXPECT_EQ(model->setInferencePrecision("int8").code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(model->inferencePrecision(), "fp32");
}

TEST(ModelZoo, FlopCountMatchesHandCount) {
  ModelSpec s;
  s.architecture = "cnn";
  s.filters = {4};
  s.kernels = {3};
  s.pool = 2;
  s.head = "flatten";
  // conv 4 x 2 x 3 x 10 = 240, dense (4 x 5) x 2 classes = 40.
  EXPECT_DOUBLE_EQ(multiplyAddsPerPass(s, 2, 10, 2), 280);
  s.head = "gap";  // dense 4 x 2
  EXPECT_DOUBLE_EQ(multiplyAddsPerPass(s, 2, 10, 2), 248);
  s.architecture = "lstm";
  s.lstm_units = {3};
  // 4 gates x 3 units x (2 + 3) x 10 steps = 600, dense 3 x 2 = 6.
  EXPECT_DOUBLE_EQ(multiplyAddsPerPass(s, 2, 10, 2), 606);
}

}  // namespace
}  // namespace regolith::classifier

namespace regolith::classifier {
namespace {

// The fast path must give the LibTorch modules' numbers.
class FastPath : public ::testing::TestWithParam<std::string> {};

TEST_P(FastPath, MatchesLibTorchModules) {
  // Every uq x (head, dropout placement): the defaults (gap, block) and the paper's.
  for (const auto& [uq, layout] :
       std::vector<std::pair<std::string, std::string>>{{"none", "gap"},
                                                        {"mc-dropout", "gap"},
                                                        {"none", "flatten"},
                                                        {"mc-dropout", "flatten"}}) {
    ModelSpec s;
    s.architecture = GetParam();
    s.uq_method = uq;
    s.head = layout;
    s.dropout_at = layout == "gap" ? "block" : "conv";
    s.filters = {6, 7, 5};
    s.kernels = {6, 5, 3};  // even and odd kernels: asymmetric "same" padding
    s.pool = 3;
    s.lstm_units = {9, 5};
    s.dropout = 0.f;  // with p = 0 the stochastic passes must equal the deterministic net
    s.mc_samples = 3;
    s.temperature = 1.7f;
    auto model = TerrainClassifier::create(s, 4, 61, 3, 5);
    ASSERT_TRUE(model.ok()) << model.status();
    // Non-trivial BatchNorm statistics: train briefly.
    TrainOptions o;
    o.epochs = 1;
    o.fit_temperature = false;
    ASSERT_TRUE(model->train(toyBatch(40, 4, 61, 1), toyBatch(8, 4, 61, 2), o).ok());
    ASSERT_TRUE(model->usesFastInference());
    const auto test = toyBatch(11, 4, 61, 3);  // two chunks of 20 rows with 3 passes
    auto fast = model->predict(test);
    model->setFastInference(false);
    ASSERT_FALSE(model->usesFastInference());
    auto slow = model->predict(test);
    ASSERT_TRUE(fast.ok() && slow.ok());
    ASSERT_EQ(fast->mc_samples, slow->mc_samples);
    const float diff = (fast->mean_probabilities - slow->mean_probabilities).cwiseAbs().maxCoeff();
    EXPECT_LT(diff, 1e-5f) << GetParam() << " + " << uq << " + " << layout;
  }
}

TEST_P(FastPath, DropoutPassesDifferAndAverageLikeLibTorch) {
  for (const std::string placement : {"block", "conv"}) {
    SCOPED_TRACE(placement);
    ModelSpec s;
    s.architecture = GetParam();
    s.dropout_at = placement;
    s.filters = {8, 8};
    s.kernels = {5, 3};
    s.lstm_units = {8};
    s.dropout = 0.3f;
    s.mc_samples = 400;
    auto model = TerrainClassifier::create(s, 3, 32, 2, 5);
    ASSERT_TRUE(model.ok());
    expectPassesSpreadLikeLibTorch(*model, toyBatch(4, 3, 32, 3));
  }
}

INSTANTIATE_TEST_SUITE_P(PaperModels, FastPath, ::testing::Values("cnn", "lstm", "cnn-lstm"),
                         [](const auto& info) {
                           std::string n = info.param;
                           for (auto& c : n) c = c == '-' ? '_' : c;
                           return n;
                         });

}  // namespace
}  // namespace regolith::classifier

namespace regolith::classifier {
namespace {

TEST(ModelZoo, EnsembleOfMcDropoutMembersRunsEveryMemberMTimes) {
  ModelSpec s;
  s.uq_method = "ensemble";
  s.member_uq = "mc-dropout";
  s.ensemble_members = 3;
  s.mc_samples = 4;
  s.filters = {8};
  s.kernels = {5};
  auto m = TerrainClassifier::create(s, 3, 32, 2, 2);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(passesPerPrediction(s), 12);
  auto p = m->predict(toyBatch(5, 3, 32, 1));
  ASSERT_TRUE(p.ok()) << p.status();
  EXPECT_EQ(p->mc_samples, 12);
  for (int i = 0; i < 5; ++i) EXPECT_GT(p->pass_spread[i], 0);
  s.member_uq = "flipout";
  EXPECT_EQ(TerrainClassifier::create(s, 3, 32, 2, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
}

// The novelty model's features (the head's input, no dropout) come from the fast path too,
// equal to the LibTorch modules' in their order: time averages, the flattened [channel][step]
// head, the last LSTM state, both stacks of raw+spectrogram, member 0 of an ensemble.
TEST(ModelZoo, FeaturesOnTheFastPathEqualTheModules) {
  struct Case {
    std::string arch, head, front_end, uq;
  };
  for (const Case& c : std::vector<Case>{{"cnn", "gap", "raw", "mc-dropout"},
                                         {"cnn", "flatten", "raw", "mc-dropout"},
                                         {"cnn", "flatten", "spectrogram", "mc-dropout"},
                                         {"cnn", "gap", "raw+spectrogram", "mc-dropout"},
                                         {"cnn-lstm", "gap", "raw", "mc-dropout"},
                                         {"lstm", "gap", "raw", "mc-dropout"},
                                         {"cnn", "gap", "raw", "ensemble"}}) {
    SCOPED_TRACE(c.arch + " " + c.head + " " + c.front_end + " " + c.uq);
    ModelSpec s = tinySpec(c.uq);
    s.architecture = c.arch;
    s.head = c.head;
    s.front_end = c.front_end;
    s.spectrogram_frame = 8;
    s.spectrogram_hop = 4;
    s.spectrogram_filters = {5};
    s.spectrogram_kernels = {3};
    s.lstm_units = {6};
    s.ensemble_members = 2;
    auto m = TerrainClassifier::create(s, 3, 32, 2, 7);
    ASSERT_TRUE(m.ok()) << m.status();
    TrainOptions o;  // batch-norm statistics away from the identity
    o.epochs = 2;
    o.learning_rate = 1e-2;
    ASSERT_TRUE(m->train(toyBatch(48, 3, 32, 1), toyBatch(16, 3, 32, 2), o).ok());
    const auto test = toyBatch(23, 3, 32, 3);  // more than one chunk of 20
    auto fast = m->features(test.data.data(), test.count);
    auto again = m->features(test.data.data(), test.count);
    m->setFastInference(false);
    auto slow = m->features(test.data.data(), test.count);
    ASSERT_TRUE(fast.ok() && again.ok() && slow.ok());
    ASSERT_EQ(fast->rows(), 23);
    ASSERT_EQ(fast->cols(), slow->cols());
    EXPECT_EQ(fast->cols(), m->featureCount());
    EXPECT_TRUE(*fast == *again) << "dropout reached the features";
    EXPECT_LT((*fast - *slow).cwiseAbs().maxCoeff(), 1e-4f * (1 + slow->cwiseAbs().maxCoeff()));
    EXPECT_GT(slow->cwiseAbs().maxCoeff(), 1e-3f) << "all-zero features: the check is empty";
  }
}

// Ensembles run on the fast path, one network per member, with the LibTorch modules' numbers:
// exactly where the passes are deterministic (members of their own, or MC dropout at p = 0),
// statistically where dropout is on.
TEST(ModelZoo, EnsemblesRunOnTheFastPathMemberByMember) {
  for (const std::string arch : {"cnn", "cnn-lstm"}) {
    for (const std::string member_uq : {"none", "mc-dropout"}) {
      SCOPED_TRACE(arch + " ensemble of " + member_uq);
      ModelSpec s = tinySpec("ensemble");
      s.architecture = arch;
      s.lstm_units = {6};
      s.member_uq = member_uq;
      s.ensemble_members = 3;
      s.mc_samples = 4;
      s.dropout = 0.f;
      auto m = TerrainClassifier::create(s, 3, 32, 2, 7);
      ASSERT_TRUE(m.ok()) << m.status();
      TrainOptions o;  // batch-norm statistics away from the identity, members apart
      o.epochs = 2;
      o.learning_rate = 1e-2;
      ASSERT_TRUE(m->train(toyBatch(48, 3, 32, 1), toyBatch(16, 3, 32, 2), o).ok());
      ASSERT_TRUE(m->usesFastInference());
      const auto test = toyBatch(9, 3, 32, 3);
      auto fast = m->predict(test);
      m->setFastInference(false);
      auto slow = m->predict(test);
      ASSERT_TRUE(fast.ok() && slow.ok());
      EXPECT_EQ(fast->mc_samples, passesPerPrediction(s));
      EXPECT_LT((fast->mean_probabilities - slow->mean_probabilities).cwiseAbs().maxCoeff(), 1e-4f);
      for (int i = 0; i < test.count; ++i) {
        EXPECT_NEAR(fast->pass_spread[i], slow->pass_spread[i], 1e-4f);
        EXPECT_NEAR(fast->mutual_information[i], slow->mutual_information[i], 1e-4f);
      }
      EXPECT_GT(slow->pass_spread.maxCoeff(), 1e-3f) << "the members agree: the check is empty";
    }
  }
  ModelSpec s = tinySpec("ensemble");
  s.member_uq = "mc-dropout";
  s.ensemble_members = 2;
  s.mc_samples = 200;
  auto m = TerrainClassifier::create(s, 3, 32, 2, 7);
  ASSERT_TRUE(m.ok()) << m.status();
  TrainOptions o;
  o.epochs = 2;
  ASSERT_TRUE(m->train(toyBatch(48, 3, 32, 1), toyBatch(16, 3, 32, 2), o).ok());
  expectPassesSpreadLikeLibTorch(*m, toyBatch(6, 3, 32, 3));
}

}  // namespace
}  // namespace regolith::classifier
