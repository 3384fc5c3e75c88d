// The accuracy guard of int16 and bf16 inference (#20): a CNN-LSTM and the defaults (an ensemble of
// 3 MC-dropout CNNs) trained briefly on the real Vulpi recordings and on a simulated site, then
// every test window predicted in fp32 and in each reduced precision with the same dropout masks.
// The argmax must agree on >= 99.9 % of the windows, every mean probability within 1e-2, and the
// top-label ECE and AUROC(entropy -> error) within 0.005.
#include <gtest/gtest.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <iostream>

#include "../SmallSite.h"
#include "regolith/classifier/Metrics.h"
#include "regolith/classifier/TerrainClassifier.h"
#include "regolith/classifier/Training.h"

namespace regolith::classifier {
namespace {

ModelSpec cnnLstm() {
  ModelSpec m;
  m.architecture = "cnn-lstm";
  m.filters = {16};
  m.kernels = {5};
  m.pool = 2;
  m.lstm_units = {32};
  m.uq_method = "mc-dropout";  // the paper's: one network
  return m;
}

// A CNN whose k = 11 layer (32 -> 96 filters) runs as the block transform in int16 on Vulpi's
// 85-sample windows (BlockTransform.ChosenForLongKernelsOnWideLayersOnly checks the choice):
// the transform's point products on trained weights.
ModelSpec transformedCnn() {
  ModelSpec m;
  m.architecture = "cnn";
  m.filters = {32, 96};
  m.kernels = {5, 11};
  m.pool = 2;
  m.uq_method = "mc-dropout";
  return m;
}

// Every reduced precision this CPU runs (int16, bf16) against fp32 on the same trained model.
void expectReducedPrecisionWithinTheGuard(const std::string& data,
                                          const telemetry::WindowSpec& windows,
                                          const ModelSpec& m) {
  SplitOptions split;
  split.block_seconds = 5;
  auto loaded = loadTrainingData(data, "", "fused", nullptr, windows, split, std::nullopt);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  const auto& parts = loaded->parts;
  const int classes = static_cast<int>(loaded->dataset.class_names.size());
  auto model = TerrainClassifier::create(m, parts.train.channels, parts.train.window, classes, 1);
  ASSERT_TRUE(model.ok()) << model.status();
  TrainOptions o;
  o.epochs = 3;
  o.seed = 1;
  o.threads = 1;
  ASSERT_TRUE(model->train(parts.train, parts.validation, o).ok());
  ASSERT_TRUE(model->usesFastInference());
  ASSERT_EQ(model->inferencePrecision(), "fp32");
  model->seedInference(7);
  auto fp32 = model->predict(parts.test);
  ASSERT_TRUE(fp32.ok());
  for (const std::string precision : {"int16", "bf16"}) {
    ASSERT_TRUE(model->setInferencePrecision(precision).ok());
    if (model->inferencePrecision() != precision) {
      std::cout << precision << " does not run here (runs " << model->inferencePrecision() << ")\n";
      continue;
    }
    SCOPED_TRACE(precision);
    model->seedInference(7);  // the same dropout masks
    auto reduced = model->predict(parts.test);
    ASSERT_TRUE(reduced.ok());
    const int n = fp32->windows();
    ASSERT_GT(n, 200);
    int agree = 0;
    for (int i = 0; i < n; ++i) agree += fp32->predictedClass(i) == reduced->predictedClass(i);
    EXPECT_GE(agree, 0.999 * n) << agree << " of " << n;
    const float worst =
        (fp32->mean_probabilities - reduced->mean_probabilities).cwiseAbs().maxCoeff();
    EXPECT_LE(worst, 1e-2f);
    EXPECT_GT(worst, 0.f);  // the two really ran in different arithmetic
    const auto a = computeMetrics(*fp32, parts.test.labels, classes);
    const auto b = computeMetrics(*reduced, parts.test.labels, classes);
    EXPECT_NEAR(a.ece_top_label, b.ece_top_label, 0.005);
    // NaN in both when the test part holds no error to rank (a model that makes none).
    const auto sameAuroc = [](double x, double y) {
      return std::isnan(x) ? std::isnan(y) : std::abs(x - y) <= 0.005;
    };
    EXPECT_TRUE(sameAuroc(a.auroc_error_entropy, b.auroc_error_entropy))
        << a.auroc_error_entropy << " / " << b.auroc_error_entropy;
    EXPECT_TRUE(sameAuroc(a.auroc_error_mutual_information, b.auroc_error_mutual_information))
        << a.auroc_error_mutual_information << " / " << b.auroc_error_mutual_information;
    std::cout << data << ", " << m.architecture << " " << m.uq_method << ", " << precision << ": "
              << n << " windows, argmax agrees on " << agree << ", max |dp| " << worst << ", ECE "
              << a.ece_top_label << " / " << b.ece_top_label << ", AUROC " << a.auroc_error_entropy
              << " / " << b.auroc_error_entropy << "\n";
  }
}

const std::string vulpi() { return std::string(REGOLITH_SOURCE_DIR) + "/data/specs/vulpi.yaml"; }

TEST(ReducedPrecision, Int16AndBf16StayWithinTheGuardOnVulpi) {
  expectReducedPrecisionWithinTheGuard(vulpi(), {85, 10, 1}, cnnLstm());
  expectReducedPrecisionWithinTheGuard(vulpi(), {85, 10, 1}, ModelSpec{});
  expectReducedPrecisionWithinTheGuard(vulpi(), {85, 10, 1}, transformedCnn());
}

TEST(ReducedPrecision, Int16AndBf16StayWithinTheGuardOnTheSimulator) {
  const auto dir =
      std::filesystem::temp_directory_path() / ("regolith-int16-" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  auto logs = regolith::testing::simulateSmallSite(dir);
  ASSERT_TRUE(logs.ok()) << logs.status();
  expectReducedPrecisionWithinTheGuard(*logs, {100, 10, 1}, cnnLstm());
  expectReducedPrecisionWithinTheGuard(*logs, {100, 10, 1}, ModelSpec{});
  std::filesystem::remove_all(dir);
}

}  // namespace
}  // namespace regolith::classifier
