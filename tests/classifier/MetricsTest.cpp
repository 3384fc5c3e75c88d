#include <gtest/gtest.h>

#include <cmath>
#include <random>

#include "regolith/classifier/Metrics.h"

namespace regolith::classifier {
namespace {

TEST(Uncertainty, MutualInformationIsZeroWhenPassesAgree) {
  // Two passes, one window, two classes, identical passes.
  const float passes[] = {0.7f, 0.3f, 0.7f, 0.3f};
  const auto p = summarisePasses(passes, 2, 1, 2);
  EXPECT_NEAR(p.mean_probabilities(0, 0), 0.7f, 1e-6);
  const float h = -(0.7f * std::log(0.7f) + 0.3f * std::log(0.3f));
  EXPECT_NEAR(p.predictive_entropy[0], h, 1e-5);
  EXPECT_NEAR(p.mutual_information[0], 0, 1e-6);
}

TEST(Uncertainty, DisagreeingPassesCarryEpistemicUncertainty) {
  const float passes[] = {1.0f, 0.0f, 0.0f, 1.0f};  // confident but contradictory passes
  const auto p = summarisePasses(passes, 2, 1, 2);
  EXPECT_NEAR(p.predictive_entropy[0], std::log(2.0f), 1e-5);
  EXPECT_NEAR(p.expected_entropy[0], 0, 1e-6);
  EXPECT_NEAR(p.mutual_information[0], std::log(2.0f), 1e-5);
  EXPECT_NEAR(p.pass_spread[0], 0.5f, 1e-6);
}

// Two predictions joined row after row; a figure only one of them has is left out.
TEST(Uncertainty, ConcatenatedPredictionsKeepEveryRowInOrder) {
  const float a_passes[] = {0.9f, 0.1f, 0.2f, 0.8f, 0.7f, 0.3f, 0.4f, 0.6f};  // 2 passes, 2 windows
  const float b_passes[] = {0.5f, 0.5f, 0.1f, 0.9f};                          // 2 passes, 1 window
  Prediction a = summarisePasses(a_passes, 2, 2, 2);
  Prediction b = summarisePasses(b_passes, 2, 1, 2);
  a.novelty_score = Eigen::VectorXf::Constant(2, 0.5f);
  b.novelty_score = Eigen::VectorXf::Constant(1, 3.0f);
  a.waveform_residual = Eigen::VectorXf::Constant(2, 1.0f);  // b has none
  const Prediction joined = concatenate(a, b);
  ASSERT_EQ(joined.windows(), 3);
  EXPECT_EQ(joined.mc_samples, 2);
  for (int i = 0; i < 3; ++i) {
    const Prediction& from = i < 2 ? a : b;
    const int row = i < 2 ? i : 0;
    EXPECT_EQ(joined.mean_probabilities.row(i), from.mean_probabilities.row(row)) << i;
    EXPECT_EQ(joined.predictive_entropy[i], from.predictive_entropy[row]) << i;
    EXPECT_EQ(joined.mutual_information[i], from.mutual_information[row]) << i;
    EXPECT_EQ(joined.novelty_score[i], from.novelty_score[row]) << i;
  }
  EXPECT_EQ(joined.waveform_residual.size(), 0);
  EXPECT_EQ(joined.feature_density_nll.size(), 0);
}

TEST(Metrics, TopLabelEceByHand) {
  // Bin (0.8, 0.8667]: confidences 0.85 x 2, one right -> |0.5 - 0.85| = 0.35 weight 2/4.
  // Bin (0.9333, 1.0]: confidence 1.0 x 2, both right -> 0.
  EXPECT_NEAR(topLabelEce({0.85f, 0.85f, 1.0f, 1.0f}, {true, false, true, true}), 0.175, 1e-6);
  // Confidence 0 lands in the first bin; empty bins contribute nothing.
  EXPECT_NEAR(topLabelEce({0.0f}, {false}), 0.0, 1e-9);
}

// The floor is what a calibrated model scores: outcomes drawn with exactly the confidences give
// an ECE about the floor, and the floor shrinks as windows grow in number (about 1 / sqrt(n)).
TEST(Metrics, CalibratedEceFloorIsTheEceOfACalibratedModel) {
  std::mt19937 rng(3);
  std::uniform_real_distribution<float> conf(0.6f, 1.f), u(0.f, 1.f);
  const auto sample = [&](int n) {
    std::vector<float> c(static_cast<std::size_t>(n));
    for (auto& v : c) v = conf(rng);
    return c;
  };
  const auto small = sample(300), large = sample(30000);
  const double floor_small = calibratedEceFloor(small), floor_large = calibratedEceFloor(large);
  EXPECT_GT(floor_small, 0.02) << "a few hundred windows: a visible floor";
  EXPECT_LT(floor_large, floor_small / 5);
  EXPECT_DOUBLE_EQ(calibratedEceFloor(small), floor_small) << "reproducible";
  double measured = 0;
  for (int trial = 0; trial < 100; ++trial) {
    std::vector<bool> correct(small.size());
    for (std::size_t i = 0; i < small.size(); ++i) correct[i] = u(rng) < small[i];
    measured += topLabelEce(small, correct) / 100;
  }
  EXPECT_NEAR(measured, floor_small, 0.15 * floor_small);
  // Certain and right: no noise at all; an empty sample: nothing to measure.
  EXPECT_EQ(calibratedEceFloor(std::vector<float>(50, 1.f)), 0);
  EXPECT_EQ(calibratedEceFloor({}), 0);
}

TEST(Metrics, AccuracyF1AndConfusion) {
  Prediction p = summarisePasses(
      std::vector<float>{0.9f, 0.1f, 0.2f, 0.8f, 0.6f, 0.4f, 0.3f, 0.7f}.data(), 1, 4, 2);
  const auto m = computeMetrics(p, {0, 1, 1, 1}, 2);
  EXPECT_DOUBLE_EQ(m.accuracy, 0.75);
  EXPECT_EQ(m.confusion[1][0], 1);
  EXPECT_NEAR(m.f1_per_class[0], 2.0 / 3.0, 1e-9);  // tp 1, fp 1, fn 0
  EXPECT_NEAR(m.f1_per_class[1], 0.8, 1e-9);        // tp 2, fp 0, fn 1
  EXPECT_NEAR(m.f1_weighted, 0.25 * 2.0 / 3.0 + 0.75 * 0.8, 1e-9);
}

TEST(Metrics, AurocByHand) {
  // Errors (positive) should carry higher entropy; one tie between a positive and a negative.
  EXPECT_NEAR(auroc({0.1f, 0.2f, 0.9f, 0.8f}, {false, false, true, true}), 1.0, 1e-12);
  EXPECT_NEAR(auroc({0.9f, 0.8f, 0.1f, 0.2f}, {false, false, true, true}), 0.0, 1e-12);
  EXPECT_NEAR(auroc({0.5f, 0.5f, 0.9f}, {true, false, false}), 0.25, 1e-12);  // (0.5 + 0) / 2
  EXPECT_NEAR(auroc({0.1f, 0.2f}, {false, false}), 0.5, 1e-12);               // no errors at all
}

TEST(Metrics, BinaryEceAndCoverageByHand) {
  // Bin (0.8, 0.867]: p = 0.85 twice, one positive -> |0.5 - 0.85| weight 1/2; bin of 0.0: one
  // negative, mean predicted 0 -> 0.
  EXPECT_NEAR(binaryEce({0.85f, 0.85f, 0.0f, 0.0f}, {true, false, false, false}), 0.175, 1e-6);
  EXPECT_NEAR(binaryEce({1.0f, 0.0f}, {true, false}), 0.0, 1e-9);
  // Keeping the 50 % least uncertain: the two right answers.
  EXPECT_DOUBLE_EQ(accuracyAtCoverage({0.1f, 0.9f, 0.2f, 0.8f}, {true, false, true, false}, 0.5),
                   1.0);
  EXPECT_DOUBLE_EQ(accuracyAtCoverage({0.1f, 0.9f, 0.2f, 0.8f}, {true, false, true, false}, 1.0),
                   0.5);
}

TEST(Metrics, MutualInformationRanksErrorsOnItsOwn) {
  // Two passes per window. Windows 0 and 1 are right; the passes agree on 0 and on the wrong
  // window 2 and disagree on 1. Entropy ranks the error above both right windows; MI ties it
  // with window 0 (both 0) and ranks it below window 1: (1/2 + 0) / 2.
  const std::vector<float> passes = {0.9f, 0.1f, 0.8f, 0.2f, 0.55f, 0.45f,   // pass 1
                                     0.9f, 0.1f, 0.6f, 0.4f, 0.55f, 0.45f};  // pass 2
  const Prediction p = summarisePasses(passes.data(), 2, 3, 2);
  const auto m = computeMetrics(p, {0, 0, 1}, 2);
  EXPECT_GT(p.mutual_information[1], p.mutual_information[2]);
  EXPECT_DOUBLE_EQ(m.auroc_error_entropy, 1.0);
  EXPECT_DOUBLE_EQ(m.auroc_error_mutual_information, 0.25);
}

TEST(Metrics, AurocIsUndefinedWithoutErrorsToRank) {
  // Every window right: nothing to rank. A 0.5 there would read as "entropy ranks this fold's
  // errors no better than chance" and pull a worst-fold figure down to it.
  const Prediction right =
      summarisePasses(std::vector<float>{0.9f, 0.1f, 0.3f, 0.7f}.data(), 1, 2, 2);
  const auto m = computeMetrics(right, {0, 1}, 2);
  EXPECT_DOUBLE_EQ(m.accuracy, 1.0);
  EXPECT_TRUE(std::isnan(m.auroc_error_entropy));
  EXPECT_TRUE(std::isnan(m.auroc_error_mutual_information));
  const auto wrong = computeMetrics(right, {1, 0}, 2);  // every window wrong
  EXPECT_TRUE(std::isnan(wrong.auroc_error_entropy));
  EXPECT_FALSE(std::isnan(computeMetrics(right, {0, 0}, 2).auroc_error_entropy));

  EXPECT_TRUE(std::isnan(pooledMetrics(windowOutcomes(right, {0, 1})).auroc_error_entropy));
}

TEST(Metrics, BrierNllEntropySplitsAndSelection) {
  // Two windows: right with p = (0.9, 0.1), wrong with p = (0.6, 0.4) for true class 1.
  const Prediction p = summarisePasses(std::vector<float>{0.9f, 0.1f, 0.6f, 0.4f}.data(), 1, 2, 2);
  const auto m = computeMetrics(p, {0, 1}, 2);
  EXPECT_NEAR(m.brier, ((0.01 + 0.01) + (0.36 + 0.36)) / 2, 1e-6);
  EXPECT_NEAR(m.nll, -(std::log(0.9) + std::log(0.4)) / 2, 1e-6);
  EXPECT_NEAR(m.entropy_tn, p.predictive_entropy[0], 1e-6);  // predicted 0, true 0
  EXPECT_NEAR(m.entropy_fn, p.predictive_entropy[1], 1e-6);  // predicted 0, true 1
  EXPECT_TRUE(std::isnan(m.entropy_tp));
  EXPECT_GT(m.entropy_incorrect_mean, m.entropy_correct_mean);
  EXPECT_DOUBLE_EQ(m.auroc_error_entropy, 1.0);
  EXPECT_FALSE(m.selected);  // F1 of class 1 is 0
  const Prediction good =
      summarisePasses(std::vector<float>{0.999f, 0.001f, 0.001f, 0.999f}.data(), 1, 2, 2);
  EXPECT_TRUE(computeMetrics(good, {0, 1}, 2).selected);
}

// Random predictions of `windows` windows (3 MC passes, 3 classes) and their labels, with about
// a quarter wrong.
std::pair<Prediction, std::vector<std::int32_t>> randomPrediction(int windows, std::mt19937& rng) {
  std::uniform_real_distribution<float> u(0.f, 1.f);
  std::vector<float> passes;
  std::vector<std::int32_t> labels;
  for (int pass = 0; pass < 3; ++pass) {
    for (int i = 0; i < windows; ++i) {
      float p[3] = {u(rng) + 2.f * (i % 3 == 0), u(rng) + 2.f * (i % 3 == 1), u(rng)};
      const float sum = p[0] + p[1] + p[2];
      for (float v : p) passes.push_back(v / sum);
    }
  }
  for (int i = 0; i < windows; ++i) labels.push_back(u(rng) < 0.75f ? i % 3 : 2);
  return {summarisePasses(passes.data(), 3, windows, 3), labels};
}

// Outcomes pooled from two predictions give exactly the figures of one prediction over all their
// windows: the out-of-fold figures are the usual ones, over more windows.
TEST(Metrics, PooledOutcomesGiveOnePredictionsFiguresOverAllWindows) {
  std::mt19937 rng(5);
  const auto [a, labels_a] = randomPrediction(300, rng);
  const auto [b, labels_b] = randomPrediction(200, rng);
  auto outcomes = windowOutcomes(a, labels_a);
  ASSERT_EQ(outcomes.size(), 300u);
  EXPECT_FLOAT_EQ(outcomes[7].confidence, a.mean_probabilities(7, a.predictedClass(7)));
  EXPECT_FLOAT_EQ(outcomes[7].true_probability, a.mean_probabilities(7, labels_a[7]));
  EXPECT_EQ(outcomes[7].correct, a.predictedClass(7) == labels_a[7]);
  const auto more = windowOutcomes(b, labels_b);
  outcomes.insert(outcomes.end(), more.begin(), more.end());

  std::vector<float> passes;  // a's then b's windows, pass by pass: one 500-window prediction
  for (int pass = 0; pass < 3; ++pass) {
    for (const auto* p : {&a, &b}) {
      for (int i = 0; i < p->windows(); ++i) {
        for (int k = 0; k < 3; ++k) passes.push_back(p->mean_probabilities(i, k));
      }
    }
  }
  // Identical passes (the means of a's and b's): the same probabilities and entropies; MI is
  // then 0, so its AUROC is checked against the parts' own below.
  const Prediction all = summarisePasses(passes.data(), 3, 500, 3);
  std::vector<std::int32_t> labels = labels_a;
  labels.insert(labels.end(), labels_b.begin(), labels_b.end());
  const auto whole = computeMetrics(all, labels, 3);
  const auto pooled = pooledMetrics(outcomes);
  EXPECT_EQ(pooled.windows, 500);
  EXPECT_NEAR(pooled.accuracy, whole.accuracy, 1e-12);
  EXPECT_GT(pooled.accuracy, 0.5);
  EXPECT_LT(pooled.accuracy, 0.95);
  EXPECT_NEAR(pooled.ece_top_label, whole.ece_top_label, 1e-6);
  EXPECT_NEAR(pooled.ece_top_label_floor, whole.ece_top_label_floor, 1e-6);
  EXPECT_NEAR(pooled.nll, whole.nll, 1e-5);
  EXPECT_NEAR(pooled.auroc_error_entropy, whole.auroc_error_entropy, 1e-9);
  // The windows' own MI, pooled: between the parts' AUROCs is not guaranteed, but it is a real
  // ranking, not the undefined one.
  EXPECT_FALSE(std::isnan(pooled.auroc_error_mutual_information));
  // More windows, a lower floor than either part's.
  EXPECT_LT(pooled.ece_top_label_floor, computeMetrics(a, labels_a, 3).ece_top_label_floor);
  EXPECT_EQ(pooledMetrics({}).windows, 0);
}

}  // namespace
}  // namespace regolith::classifier
