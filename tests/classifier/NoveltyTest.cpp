#include <gtest/gtest.h>

#include <cmath>
#include <filesystem>
#include <fstream>
#include <random>

#include "regolith/classifier/Metrics.h"
#include "regolith/classifier/Novelty.h"

namespace regolith::classifier {
namespace {

constexpr double kPi = 3.14159265358979323846;

// Normalised windows of "terrain" kinds: each kind shakes channel 0 at its own frequency
// (cycles per window) with noise on every channel.
WindowBatch terrain(const std::vector<double>& cycles_per_kind, int per_kind, int channels,
                    int samples, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> noise(0, 0.3f);
  std::uniform_real_distribution<double> phase(0, 2 * kPi);
  WindowBatch b;
  b.channels = channels, b.window = samples;
  for (std::size_t k = 0; k < cycles_per_kind.size(); ++k) {
    for (int i = 0; i < per_kind; ++i) {
      b.labels.push_back(static_cast<int>(k));
      const double ph = phase(rng);
      for (int c = 0; c < channels; ++c) {
        for (int t = 0; t < samples; ++t) {
          const double signal =
              c == 0 ? std::sin(2 * kPi * cycles_per_kind[k] * t / samples + ph) : 0.0;
          b.data.push_back(static_cast<float>(signal) + noise(rng));
        }
      }
      ++b.count;
    }
  }
  return b;
}

TEST(WindowSignature, PutsASinusoidsEnergyInItsBand) {
  const int samples = 128;
  std::vector<float> w(2 * samples, 0.0f);  // channel 1 stays flat
  for (int t = 0; t < samples; ++t) w[t] = static_cast<float>(std::sin(2 * kPi * 40 * t / samples));
  std::vector<double> sig(2 * kSignaturePerChannel);
  windowSignature(w.data(), 2, samples, sig.data());
  // 64 bins above DC, 8 per band: bin 40 is in band 4, bins [33, 41).
  int loudest = 0;
  for (int b = 1; b < kSignatureBands; ++b)
    if (sig[2 + b] > sig[2 + loudest]) loudest = b;
  EXPECT_EQ(loudest, 4);
  EXPECT_NEAR(sig[0], 0.0, 1e-6);
  EXPECT_NEAR(sig[1], 0.5 * std::log(0.5), 1e-3);  // spread of a unit sinusoid
  for (double v : sig) EXPECT_TRUE(std::isfinite(v)) << "a flat channel stays finite";
}

TEST(ScoreQuantiles, ShareIsTheEmpiricalDistributionAndKeepsRankingBeyondIt) {
  std::vector<double> scores;
  for (int i = 0; i <= 1000; ++i) scores.push_back(i / 1000.0);
  const auto q = ScoreQuantiles::of(scores);
  ASSERT_EQ(q.knots().size(), 101u);
  EXPECT_NEAR(q.share(0.25), 0.25, 1e-9);
  EXPECT_NEAR(q.share(0.999), 0.999, 1e-9);
  EXPECT_EQ(q.share(-1), 0);
  EXPECT_NEAR(q.share(1.0), 1.0, 1e-12);
  EXPECT_GT(q.share(2.0), q.share(1.5));
  EXPECT_GT(q.share(1.5), 1.0);
}

TEST(NoveltyModel, FlagsAboutTheFalseAlarmShareOfKnownTerrainAndMostOfAnUnseenKind) {
  const int channels = 3, samples = 64;
  const auto train = terrain({3, 12}, 150, channels, samples, 1);
  const auto validation = terrain({3, 12}, 100, channels, samples, 2);
  const auto known = terrain({3, 12}, 100, channels, samples, 3);
  const auto unseen = terrain({24}, 100, channels, samples, 4);
  // A classifier that is sure of everything: entropy alone cannot tell the unseen kind apart.
  std::vector<double> validation_entropy(static_cast<std::size_t>(validation.count));
  std::mt19937 rng(5);
  std::uniform_real_distribution<double> confident(0.0, 0.05);
  for (auto& h : validation_entropy) h = static_cast<float>(confident(rng));  // as predicted
  auto model = NoveltyModel::fit(train, validation, validation_entropy, 2, 0.05, nullptr, nullptr,
                                 &validation.labels);  // predicted as labelled
  ASSERT_TRUE(model.ok()) << model.status();
  ASSERT_EQ(model->waveform_class_scores.size(), 2u);  // 100 validation windows each
  EXPECT_FALSE(model->waveform_class_scores[0].empty());
  EXPECT_FALSE(model->waveform_class_scores[1].empty());
  ASSERT_TRUE(model->density.has_value());
  EXPECT_EQ(model->density->classesKept(), 2);

  // Each window predicted as its label (the unseen kind's windows carry label 0).
  const auto predictedAsLabelled = [](const WindowBatch& b) {
    Prediction p;
    p.mean_probabilities = ProbabilityMatrix::Zero(b.count, 2);
    for (int i = 0; i < b.count; ++i) p.mean_probabilities(i, b.labels[i]) = 1;
    return p;
  };
  const auto scores = [&](const WindowBatch& b) {
    Prediction p = predictedAsLabelled(b);
    p.predictive_entropy = Eigen::VectorXf::Zero(b.count);
    for (int i = 0; i < b.count; ++i) p.predictive_entropy[i] = static_cast<float>(confident(rng));
    return model->score(p, b.data.data(), b.count);
  };
  const auto on_validation = [&] {
    Prediction p = predictedAsLabelled(validation);
    p.predictive_entropy.resize(validation.count);
    for (int i = 0; i < validation.count; ++i)
      p.predictive_entropy[i] = static_cast<float>(validation_entropy[static_cast<std::size_t>(i)]);
    return model->score(p, validation.data.data(), validation.count);
  }();
  int flagged = 0;
  for (int i = 0; i < validation.count; ++i) flagged += on_validation[i] > 1;
  EXPECT_LE(flagged, 10);  // 5 % of 200, a share not exceeded
  EXPECT_GE(flagged, 7);

  const auto k = scores(known), u = scores(unseen);
  std::vector<float> all;
  std::vector<bool> is_unseen;
  int unseen_flagged = 0;
  for (int i = 0; i < known.count; ++i) all.push_back(k[i]), is_unseen.push_back(false);
  for (int i = 0; i < unseen.count; ++i) {
    all.push_back(u[i]), is_unseen.push_back(true);
    unseen_flagged += u[i] > 1;
  }
  EXPECT_GT(auroc(all, is_unseen), 0.95);
  EXPECT_GT(unseen_flagged, 80);
}

TEST(NoveltyModel, TheThresholdFlagsTheGivenShareOfValidationWindows) {
  const int channels = 3, samples = 64;
  const auto train = terrain({3, 12}, 150, channels, samples, 11);
  const auto validation = terrain({3, 12}, 100, channels, samples, 12);
  std::vector<double> entropy(static_cast<std::size_t>(validation.count));
  std::mt19937 rng(13);
  std::uniform_real_distribution<double> spread(0.0, 0.7);
  for (auto& h : entropy) h = static_cast<float>(spread(rng));  // as a prediction carries it
  Prediction p;
  p.mean_probabilities = ProbabilityMatrix::Constant(validation.count, 2, 0.5);
  p.predictive_entropy.resize(validation.count);
  for (int i = 0; i < validation.count; ++i)
    p.predictive_entropy[i] = static_cast<float>(entropy[static_cast<std::size_t>(i)]);
  double previous_threshold = 0;
  for (double share : {0.2, 0.05, 0.01}) {
    auto model = NoveltyModel::fit(train, validation, entropy, 2, share);
    ASSERT_TRUE(model.ok()) << model.status();
    EXPECT_DOUBLE_EQ(model->false_alarm, share);
    EXPECT_GT(model->threshold, previous_threshold);  // fewer flagged: a higher threshold
    previous_threshold = model->threshold;
    const auto scores = model->score(p, validation.data.data(), validation.count);
    int flagged = 0;
    for (int i = 0; i < validation.count; ++i) flagged += scores[i] > 1;
    // The share is not exceeded, and at most one window (ties aside) is left below it.
    EXPECT_LE(flagged, share * validation.count) << share;
    EXPECT_GE(flagged, share * validation.count - 2) << share;
  }
  for (double bad : {0.0, 1.0, -0.1}) {
    auto refused = NoveltyModel::fit(train, validation, entropy, 2, bad);
    EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(refused.status().message().find("false-alarm share"), std::string::npos);
  }

  // Another share without refitting, from the statistic's validation quantiles: within one
  // percentile step (two windows of 200) of what fitting at that share flags.
  auto moved = NoveltyModel::fit(train, validation, entropy, 2, 0.05);
  ASSERT_TRUE(moved.ok()) << moved.status();
  ASSERT_EQ(moved->statistic_scores.knots().size(), 101u);
  for (double share : {0.2, 0.02}) {
    ASSERT_TRUE(moved->setFalseAlarm(share).ok());
    EXPECT_DOUBLE_EQ(moved->false_alarm, share);
    const auto scores = moved->score(p, validation.data.data(), validation.count);
    int flagged = 0;
    for (int i = 0; i < validation.count; ++i) flagged += scores[i] > 1;
    EXPECT_NEAR(flagged, share * validation.count, 2.0) << share;
  }
  EXPECT_EQ(moved->setFalseAlarm(1.0).code(), absl::StatusCode::kInvalidArgument);
  moved->statistic_scores = ScoreQuantiles();  // as a bundle written before session 27
  const auto older = moved->setFalseAlarm(0.1);
  EXPECT_EQ(older.code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(older.message().find("--novelty-false-alarm"), std::string::npos) << older;
}

TEST(NoveltyModel, FisherRanksTwoRaisedSignalsAboveOneThatTheLargestShareWouldPick) {
  const int channels = 2, samples = 48;
  auto density = TerrainDensity::fit(terrain({3, 12}, 60, channels, samples, 41), 2);
  ASSERT_TRUE(density.ok()) << density.status();
  // Window a: unseen waveforms, raised density. Window b: known terrain, typical density.
  auto both = terrain({24}, 1, channels, samples, 42);
  const auto known = terrain({3}, 1, channels, samples, 43);
  both.data.insert(both.data.end(), known.data.begin(), known.data.end());
  const auto d = density->score(both.data.data(), 2);
  ASSERT_GT(d[0], d[1] + 1.0);
  NoveltyModel m;
  m.density = *density;
  // Density quantiles that put a at the 90th percentile and b below every validation window.
  const double low = d[1] + 0.5, high = low + (d[0] - low) / 0.9;
  std::vector<double> knots, uniform;
  for (int q = 0; q <= 100; ++q) knots.push_back(low + (high - low) * q / 100.0);
  for (int q = 0; q <= 100; ++q) uniform.push_back(q / 100.0);
  m.density_scores = ScoreQuantiles(knots);
  m.entropy = ScoreQuantiles(uniform);  // entropy's share is the entropy itself
  m.threshold = 1.0;
  Prediction p;
  p.predictive_entropy = Eigen::VectorXf(2);
  p.predictive_entropy << 0.90f, 0.95f;  // a: 90th percentile too; b: the 95th
  ASSERT_NEAR(m.density_scores.share(d[0]), 0.9, 1e-9);

  m.combination = NoveltyCombination::kLargestShare;
  const auto largest = m.score(p, both.data.data(), 2);
  EXPECT_NEAR(largest[0], 0.90, 1e-6);
  EXPECT_NEAR(largest[1], 0.95, 1e-6);
  m.combination = NoveltyCombination::kFisher;
  const auto fisher = m.score(p, both.data.data(), 2);
  EXPECT_NEAR(fisher[0], -2 * std::log(0.1), 1e-4);  // -log(1 - 0.9) for each signal
  EXPECT_NEAR(fisher[1], -std::log(0.05), 1e-4);     // the density adds -log(1 - 0) = 0
  EXPECT_GT(fisher[0], fisher[1]);

  // Past the largest validation score the tail keeps growing, without an infinity.
  p.predictive_entropy << 1.0f, 3.0f;
  const auto far = m.score(p, both.data.data(), 2);
  EXPECT_TRUE(std::isfinite(far[0]) && std::isfinite(far[1]));
  EXPECT_GT(far[1], far[0]);
}

TEST(NoveltyModel, RanksTheWaveformAmongValidationWindowsOfThePredictedClass) {
  const int channels = 2, samples = 48;
  const auto train = terrain({3, 12}, 40, channels, samples, 51);
  auto waveform = WaveformModel::fit(train);
  ASSERT_TRUE(waveform.ok()) << waveform.status();
  const auto probe = terrain({24}, 1, channels, samples, 52);
  const double score = waveform->score(probe.data.data(), 1)[0];
  NoveltyModel m;
  m.combination = NoveltyCombination::kLargestShare;
  m.threshold = 1.0;
  m.entropy = ScoreQuantiles({0.0, 10.0});  // entropy 0: share 0
  m.waveform = *waveform;
  m.waveform_scores = ScoreQuantiles({score - 2, score + 2});  // pooled: the median
  // Class 0's validation windows all score above the probe (rough terrain), class 1's below.
  m.waveform_class_scores = {ScoreQuantiles({score + 1, score + 3}),
                             ScoreQuantiles({score - 3, score - 1}), ScoreQuantiles()};
  const auto predicted_as = [&](int k) {
    Prediction p;
    p.predictive_entropy = Eigen::VectorXf::Zero(1);
    p.mean_probabilities = ProbabilityMatrix::Zero(1, 3);
    p.mean_probabilities(0, k) = 1;
    return m.score(p, probe.data.data(), 1)[0];
  };
  EXPECT_NEAR(predicted_as(0), 0.0, 1e-6);  // below every rough window
  EXPECT_GT(predicted_as(1), 1.0);          // beyond every smooth window: novel
  EXPECT_NEAR(predicted_as(2), 0.5, 1e-6);  // no quantiles of its own: the pooled median
}

TEST(NoveltyModel, EntropyOnlyFlagsEntropyAboveItsThreshold) {
  const auto m = NoveltyModel::entropyOnly(0.4);
  ASSERT_EQ(m.entropyThresholdNats().value_or(-1), 0.4);
  Prediction p;
  p.predictive_entropy = Eigen::VectorXf(3);
  p.predictive_entropy << 0.1f, 0.4f, 0.6f;
  const auto s = m.score(p, nullptr, 3);
  EXPECT_LE(s[0], 1);
  EXPECT_LE(s[1], 1);
  EXPECT_GT(s[2], 1);
}

TEST(WaveformModel, RanksUnfamiliarWaveformsAboveKnownOnesWhateverTheirLoudness) {
  const int channels = 3, samples = 64;
  const auto train = terrain({3, 12}, 150, channels, samples, 21);
  auto m = WaveformModel::fit(train);
  ASSERT_TRUE(m.ok()) << m.status();
  EXPECT_EQ(m->patch(), WaveformModel::patchLength(channels, samples));
  EXPECT_EQ(m->patch(), 10);      // a sixth of the window
  EXPECT_EQ(m->components(), 3);  // an eighth of 3 channels x 10 samples
  const auto known = terrain({3, 12}, 60, channels, samples, 22);
  const auto unseen = terrain({24}, 60, channels, samples, 23);
  const auto k = m->score(known.data.data(), known.count);
  const auto u = m->score(unseen.data.data(), unseen.count);
  std::vector<float> all;
  std::vector<bool> is_unseen;
  for (double v : k) all.push_back(static_cast<float>(v)), is_unseen.push_back(false);
  for (double v : u) all.push_back(static_cast<float>(v)), is_unseen.push_back(true);
  EXPECT_GT(auroc(all, is_unseen), 0.95);

  // The score is a share of each window's own variance: a known window played at half the
  // amplitude scores as it did (up to the variance floor), where a density over amplitudes
  // would call it unfamiliar.
  auto quiet = known;
  for (auto& v : quiet.data) v *= 0.5f;
  const auto q = m->score(quiet.data.data(), quiet.count);
  for (int i = 0; i < known.count; ++i) EXPECT_NEAR(q[i], k[i], 0.2) << "window " << i;
  // Scoring in one batch or one window at a time gives the same figures.
  const auto one = m->score(known.window_data(7), 1);
  EXPECT_NEAR(one[0], k[7], 1e-5);  // single-precision products, blocked differently
}

TEST(WaveformModel, RoundTripsAndRejectsAMalformedOrMismatchedFile) {
  const auto train = terrain({3, 12}, 40, 2, 48, 31);
  auto m = WaveformModel::fit(train);
  ASSERT_TRUE(m.ok()) << m.status();
  const auto path = std::filesystem::temp_directory_path() / "regolith_waveform_test.txt";
  ASSERT_TRUE(m->save(path.string()).ok());
  auto back = WaveformModel::load(path.string(), 2, 48);
  ASSERT_TRUE(back.ok()) << back.status();
  const auto probe = terrain({24}, 3, 2, 48, 32);
  const auto first = m->score(probe.data.data(), 3), again = back->score(probe.data.data(), 3);
  for (std::size_t i = 0; i < 3; ++i)
    EXPECT_NEAR(again[i], first[i], 1e-6 * (1 + std::abs(first[i])));
  auto other_shape = WaveformModel::load(path.string(), 2, 64);
  EXPECT_EQ(other_shape.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(other_shape.status().message().find("2 channels x 48 samples"), std::string::npos)
      << other_shape.status();
  std::ofstream(path) << "regolith-waveform-model 1\n2 48 8 2\n0 nan\n";
  auto broken = WaveformModel::load(path.string(), 2, 48);
  EXPECT_EQ(broken.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(broken.status().message().find(path.string()), std::string::npos);
  std::ofstream(path) << "regolith-waveform-model 1\n2 48 8 17\n";
  EXPECT_NE(WaveformModel::load(path.string(), 2, 48).status().message().find("do not fit"),
            std::string::npos);
  std::filesystem::remove(path);
  EXPECT_EQ(WaveformModel::fit(WindowBatch{}).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(WaveformModel::fit(terrain({1}, 3, 2, 3, 33)).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(FeatureDensity, RanksAFarClusterAboveKnownOnesAndRoundTrips) {
  // Two known clusters in 4-d feature space; the unseen one sits between them, off their axis.
  std::mt19937 rng(11);
  std::normal_distribution<float> n(0, 0.5f);
  const auto cluster = [&](float x, float y, int rows) {
    FeatureMatrix f(rows, 4);
    for (int i = 0; i < rows; ++i) f.row(i) << x + n(rng), y + n(rng), n(rng), n(rng);
    return f;
  };
  FeatureMatrix train(200, 4);
  train << cluster(-3, 0, 100), cluster(3, 0, 100);
  std::vector<std::int32_t> labels(200, 0);
  std::fill(labels.begin() + 100, labels.end(), 1);
  auto d = FeatureDensity::fit(train, labels, 2);
  ASSERT_TRUE(d.ok()) << d.status();
  const auto known = d->score(cluster(3, 0, 50)), unseen = d->score(cluster(0, 4, 50));
  std::vector<float> all;
  std::vector<bool> is_unseen;
  for (double v : known) all.push_back(static_cast<float>(v)), is_unseen.push_back(false);
  for (double v : unseen) all.push_back(static_cast<float>(v)), is_unseen.push_back(true);
  EXPECT_GT(auroc(all, is_unseen), 0.99);

  const auto path = std::filesystem::temp_directory_path() / "regolith_feature_density_test.txt";
  ASSERT_TRUE(d->save(path.string()).ok());
  auto back = FeatureDensity::load(path.string());
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->dims(), 4);
  const auto probe = cluster(0, 4, 3);
  const auto again = back->score(probe), first = d->score(probe);
  ASSERT_EQ(again.size(), 3u);
  for (std::size_t i = 0; i < 3; ++i) EXPECT_NEAR(again[i], first[i], 1e-6 * (1 + first[i]));
  std::ofstream(path) << "regolith-feature-density 1\n4 1\n0 0 nan\n";
  auto broken = FeatureDensity::load(path.string());
  EXPECT_EQ(broken.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(broken.status().message().find(path.string()), std::string::npos);
  std::filesystem::remove(path);
  EXPECT_EQ(FeatureDensity::fit(train, {0, 1}, 2).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(TerrainDensity, RoundTripsAndRejectsAMalformedOrMismatchedFile) {
  const auto train = terrain({3, 12}, 50, 2, 32, 7);
  auto d = TerrainDensity::fit(train, 2);
  ASSERT_TRUE(d.ok()) << d.status();
  const auto path = std::filesystem::temp_directory_path() / "regolith_density_test.txt";
  ASSERT_TRUE(d->save(path.string()).ok());
  auto back = TerrainDensity::load(path.string(), 2, 32);
  ASSERT_TRUE(back.ok()) << back.status();
  const auto a = d->score(train.data.data(), train.count);
  const auto b = back->score(train.data.data(), train.count);
  for (std::size_t i = 0; i < a.size(); ++i) EXPECT_NEAR(a[i], b[i], 1e-6 * (1 + std::abs(a[i])));

  auto mismatch = TerrainDensity::load(path.string(), 3, 32);
  EXPECT_EQ(mismatch.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(mismatch.status().message().find("2 channels"), std::string::npos);
  std::ofstream(path) << "regolith-terrain-density 1\n2 32 20 1\n0 0 nan\n";
  auto broken = TerrainDensity::load(path.string(), 2, 32);
  EXPECT_EQ(broken.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(broken.status().message().find(path.string()), std::string::npos);
  std::filesystem::remove(path);

  WindowBatch lone = terrain({3}, 1, 2, 32, 8);
  EXPECT_EQ(TerrainDensity::fit(lone, 1).status().code(), absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace regolith::classifier
