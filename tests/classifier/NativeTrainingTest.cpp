// The native trainer's gradients, batch-norm statistics and Adam steps against LibTorch's
// autograd and optimiser on the same network, written here again in LibTorch's own ops.
#include <gtest/gtest.h>
#include <torch/torch.h>

#include <map>
#include <string>

#include "../../classifier/src/NativeTrainer.h"

namespace regolith::classifier {
namespace {

namespace F = torch::nn::functional;
using torch::Tensor;

struct Case {
  std::string name, architecture, head;
  std::vector<int> filters, kernels, units;
  int pool, channels, window, classes;
};

ModelSpec specOf(const Case& c) {
  ModelSpec s;
  s.architecture = c.architecture;
  s.uq_method = "mc-dropout";
  s.filters = c.filters, s.kernels = c.kernels, s.pool = c.pool;
  s.lstm_units = c.units;
  s.head = c.head;
  return s;
}

// The network's tensors, random, with LibTorch's names; batch-norm statistics away from 0 / 1.
std::map<std::string, Tensor> randomTensors(const Case& c) {
  torch::manual_seed(7);
  std::map<std::string, Tensor> t;
  int width = c.channels, length = c.window;
  const bool convs = c.architecture != "lstm";
  for (std::size_t b = 0; convs && b < c.filters.size(); ++b) {
    const int out = c.filters[b], k = c.kernels[b];
    const auto conv = "conv" + std::to_string(b) + ".", bn = "bn" + std::to_string(b) + ".";
    t[conv + "weight"] = torch::randn({out, width, k}) / std::sqrt(double(width * k));
    t[conv + "bias"] = 0.1 * torch::randn({out});
    t[bn + "weight"] = 0.5 + torch::rand({out});
    t[bn + "bias"] = 0.2 * torch::randn({out});
    t[bn + "running_mean"] = 0.1 * torch::randn({out});
    t[bn + "running_var"] = 0.5 + torch::rand({out});
    width = out;
    length = (c.pool > 1 && length >= c.pool) ? length / c.pool : length;
  }
  for (std::size_t l = 0; l < c.units.size(); ++l) {
    const int u = c.units[l];
    const auto p = "lstm" + std::to_string(l) + ".";
    t[p + "weight_ih_l0"] = torch::randn({4 * u, width}) / std::sqrt(double(width));
    t[p + "weight_hh_l0"] = torch::randn({4 * u, u}) / std::sqrt(double(u));
    t[p + "bias_ih_l0"] = 0.1 * torch::randn({4 * u});
    t[p + "bias_hh_l0"] = 0.1 * torch::randn({4 * u});
    width = u, length = 1;
  }
  const int features = c.architecture == "cnn" && c.head == "flatten" ? width * length : width;
  t["head.weight"] = torch::randn({c.classes, features}) / std::sqrt(double(features));
  t["head.bias"] = 0.1 * torch::randn({c.classes});
  return t;
}

// The reference forward in training mode (no dropout), on tensors that require gradients.
Tensor referenceLoss(const Case& c, std::map<std::string, Tensor>& t, const Tensor& x,
                     const Tensor& y, const Tensor& class_weights) {
  Tensor h = x;
  const bool convs = c.architecture != "lstm";
  for (std::size_t b = 0; convs && b < c.filters.size(); ++b) {
    const auto conv = "conv" + std::to_string(b) + ".", bn = "bn" + std::to_string(b) + ".";
    const int k = c.kernels[b], left = (k - 1) / 2;
    h = F::pad(h, F::PadFuncOptions({left, k - 1 - left}));
    h = torch::conv1d(h, t[conv + "weight"], t[conv + "bias"]);
    h = torch::batch_norm(h, t[bn + "weight"], t[bn + "bias"], t[bn + "running_mean"],
                          t[bn + "running_var"], true, 0.1, 1e-5, false);
    h = torch::relu(h);
    if (c.pool > 1 && h.size(2) >= c.pool) h = torch::max_pool1d(h, c.pool);
  }
  Tensor features;
  if (!c.units.empty()) {
    h = h.transpose(1, 2);
    for (std::size_t l = 0; l < c.units.size(); ++l) {
      const auto p = "lstm" + std::to_string(l) + ".";
      const std::vector<Tensor> weights = {t[p + "weight_ih_l0"], t[p + "weight_hh_l0"],
                                           t[p + "bias_ih_l0"], t[p + "bias_hh_l0"]};
      const auto zeros = torch::zeros({1, h.size(0), c.units[l]});
      h = std::get<0>(torch::lstm(h, {zeros, zeros}, weights, true, 1, 0.0, true, false, true));
    }
    features = h.select(1, h.size(1) - 1);
  } else {
    features = c.head == "gap" ? h.mean(2) : h.flatten(1);
  }
  const auto logits = torch::linear(features, t["head.weight"], t["head.bias"]);
  return F::cross_entropy(logits, y, F::CrossEntropyFuncOptions().weight(class_weights));
}

LiveTensors live(std::map<std::string, Tensor>& t) {
  LiveTensors out;
  for (auto& [name, tensor] : t) out[name] = {tensor.data_ptr<float>(), tensor.sizes().vec()};
  return out;
}

float maxAbs(const Tensor& t) { return t.abs().max().item<float>(); }

class NativeTraining : public ::testing::TestWithParam<Case> {};

TEST_P(NativeTraining, GradientsAndStatisticsMatchAutograd) {
  const Case c = GetParam();
  auto native_tensors = randomTensors(c);
  auto reference = randomTensors(c);  // the same values (same seed), own storage
  NativeTrainingSetup setup;
  setup.class_weights = {0.7f, 1.6f, 1.1f};
  setup.class_weights.resize(c.classes, 1.f);
  setup.dropout = false;
  auto trainer = NativeTrainer::create(specOf(c), c.channels, c.window, c.classes,
                                       live(native_tensors), setup);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  const int n = 6;
  const auto x = torch::randn({n, c.channels, c.window});
  const auto y = torch::arange(n, torch::kInt64) % c.classes;
  const double loss = trainer->computeGradients(x.data_ptr<float>(), y.data_ptr<std::int64_t>(), n);

  for (auto& [name, tensor] : reference)
    if (name.find("running") == std::string::npos) tensor.requires_grad_(true);
  const auto weights = torch::tensor(setup.class_weights);
  const auto expected = referenceLoss(c, reference, x, y, weights);
  expected.backward();
  EXPECT_NEAR(loss, expected.item<double>(), 1e-5 * std::max(1.0, std::abs(loss)));
  for (auto& [name, tensor] : reference) {
    if (name.find("running") != std::string::npos) {
      EXPECT_LT(maxAbs(native_tensors[name] - tensor), 1e-5) << name;
      continue;
    }
    const auto& g = trainer->gradient(name);
    const auto native = torch::from_blob(const_cast<float*>(g.data()), tensor.sizes()).clone();
    const float scale = std::max(maxAbs(tensor.grad()), 1e-3f);
    EXPECT_LT(maxAbs(native - tensor.grad()) / scale, 1e-4) << name << " (largest " << scale << ")";
  }
}

// With dropout on, the gradient must be the loss's under the very masks drawn: two trainers with
// the same seed draw the same masks in the same order, so central differences of the loss,
// each from a fresh trainer, check the masks' backward passes (both conv placements, the
// LSTM's head dropout) on each tensor's largest gradients.
TEST_P(NativeTraining, GradientsWithDropoutMatchFiniteDifferencesUnderTheSameMasks) {
  const Case c = GetParam();
  ModelSpec spec = specOf(c);
  spec.dropout = 0.3f;
  spec.dropout_at = c.head == "flatten" ? "conv" : "block";
  auto tensors = randomTensors(c);
  NativeTrainingSetup setup;
  setup.seed = 5;
  const int n = 6;
  const auto x = torch::randn({n, c.channels, c.window});
  const auto y = torch::arange(n, torch::kInt64) % c.classes;
  const auto loss = [&]() {
    auto t = NativeTrainer::create(spec, c.channels, c.window, c.classes, live(tensors), setup);
    EXPECT_TRUE(t.ok()) << t.status();
    return t->computeGradients(x.data_ptr<float>(), y.data_ptr<std::int64_t>(), n);
  };
  auto trainer = NativeTrainer::create(spec, c.channels, c.window, c.classes, live(tensors), setup);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  trainer->computeGradients(x.data_ptr<float>(), y.data_ptr<std::int64_t>(), n);
  int checked = 0;
  for (auto& [name, tensor] : tensors) {
    if (name.find("running") != std::string::npos) continue;
    if (name.rfind("conv", 0) == 0 && name.find(".bias") != std::string::npos) continue;
    const std::vector<float> g = trainer->gradient(name);
    const auto largest = std::max_element(
        g.begin(), g.end(), [](float a, float b) { return std::abs(a) < std::abs(b); });
    const auto i = static_cast<std::size_t>(largest - g.begin());
    float* value = tensor.data_ptr<float>() + i;
    const float kept = *value, eps = 1e-3f;
    *value = kept + eps;
    const double up = loss();
    *value = kept - eps;
    const double down = loss();
    *value = kept;
    const double numeric = (up - down) / (2.0 * eps);
    EXPECT_NEAR(numeric, g[i], 0.05 * std::abs(g[i]) + 2e-4) << name << "[" << i << "]";
    ++checked;
  }
  EXPECT_GE(checked, 3);
}

// BF16 operands keep 8 bits of mantissa: each product's terms carry a relative rounding of
// 2^-9, FP32 sums keep it from growing with the depth.
TEST_P(NativeTraining, Bf16GradientsStayNearAutogradsFp32) {
  if (!NativeTrainer::bf16Supported()) GTEST_SKIP() << "no AVX-512 BF16 in this build";
  const Case c = GetParam();
  if (c.architecture == "lstm") GTEST_SKIP() << "no convolution: nothing runs in BF16";
  auto native_tensors = randomTensors(c);
  auto reference = randomTensors(c);
  NativeTrainingSetup setup;
  setup.dropout = false;
  setup.bf16_products = true;
  auto trainer = NativeTrainer::create(specOf(c), c.channels, c.window, c.classes,
                                       live(native_tensors), setup);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  const int n = 7;
  const auto x = torch::randn({n, c.channels, c.window});
  const auto y = torch::arange(n, torch::kInt64) % c.classes;
  const double loss = trainer->computeGradients(x.data_ptr<float>(), y.data_ptr<std::int64_t>(), n);
  for (auto& [name, tensor] : reference)
    if (name.find("running") == std::string::npos) tensor.requires_grad_(true);
  const auto expected = referenceLoss(c, reference, x, y, torch::ones({c.classes}));
  expected.backward();
  EXPECT_NEAR(loss, expected.item<double>(), 2e-2 * std::max(1.0, std::abs(loss)));
  for (auto& [name, tensor] : reference) {
    if (name.find("running") != std::string::npos) continue;
    // A conv bias before batch norm has no gradient to speak of (see the Adam test).
    if (name.rfind("conv", 0) == 0 && name.find(".bias") != std::string::npos) continue;
    const auto& g = trainer->gradient(name);
    const auto native = torch::from_blob(const_cast<float*>(g.data()), tensor.sizes()).clone();
    const float scale = maxAbs(tensor.grad());
    EXPECT_LT(maxAbs(native - tensor.grad()) / scale, 3e-2) << name << " (largest " << scale << ")";
    if (name.rfind("conv", 0) == 0) {
      EXPECT_GT(maxAbs(native - tensor.grad()), 0.f) << name << ": no rounding at all: not BF16?";
    }
  }
}

TEST_P(NativeTraining, AdamStepsWithClippingMatchLibTorchs) {
  const Case c = GetParam();
  auto native_tensors = randomTensors(c);
  auto reference = randomTensors(c);
  NativeTrainingSetup setup;
  setup.gradient_clip = 0.05;  // below the gradient's norm: clipping acts
  setup.dropout = false;
  auto trainer = NativeTrainer::create(specOf(c), c.channels, c.window, c.classes,
                                       live(native_tensors), setup);
  ASSERT_TRUE(trainer.ok()) << trainer.status();
  std::vector<Tensor> parameters;
  for (auto& [name, tensor] : reference)
    if (name.find("running") == std::string::npos)
      parameters.push_back(tensor.requires_grad_(true));
  torch::optim::Adam adam(parameters, torch::optim::AdamOptions(3e-3));
  for (int step = 0; step < 4; ++step) {
    const int n = 5;
    const auto x = torch::randn({n, c.channels, c.window});
    const auto y = (torch::arange(n, torch::kInt64) + step) % c.classes;
    trainer->step(x.data_ptr<float>(), y.data_ptr<std::int64_t>(), n, 3e-3);
    adam.zero_grad();
    referenceLoss(c, reference, x, y, torch::ones({c.classes})).backward();
    torch::nn::utils::clip_grad_norm_(parameters, setup.gradient_clip);
    adam.step();
  }
  for (auto& [name, tensor] : reference) {
    // A conv bias right before batch norm has a zero gradient up to rounding, which Adam's
    // normalised step turns into moves of either sign in both; the batch means follow it. The
    // gradient test above covers them.
    const bool washed_out =
        (name.rfind("conv", 0) == 0 && name.find(".bias") != std::string::npos) ||
        name.find("running_mean") != std::string::npos;
    if (washed_out) continue;
    // Adam moves every element by up to lr per step whatever its gradient's size, so an element
    // whose gradient is near zero amplifies rounding: allow 2 % of the 4 steps' largest move
    // (a wrong gradient or update is off by a good part of lr on many elements).
    EXPECT_LT(maxAbs(native_tensors[name] - tensor.detach()), 0.02 * 4 * 3e-3) << name;
  }
}

INSTANTIATE_TEST_SUITE_P(
    PaperShapes, NativeTraining,
    ::testing::Values(
        // The defaults' block (gap head), odd lengths so pools drop a remainder.
        Case{"gap_cnn", "cnn", "gap", {8, 6}, {7, 4}, {}, 4, 3, 45, 3},
        // The paper's flattened head, a kernel of 1 and a layer too short to pool.
        Case{"flatten_cnn", "cnn", "flatten", {5, 4, 3}, {5, 1, 3}, {}, 3, 2, 20, 2},
        Case{"cnn_lstm", "cnn-lstm", "gap", {6}, {9}, {5}, 4, 3, 41, 3},
        Case{"stacked_lstm", "lstm", "gap", {}, {}, {4, 3}, 1, 2, 9, 2}),
    [](const auto& info) { return info.param.name; });

TEST(NativeTrainer, RefusesWhatItCannotTrainAndWrongShapes) {
  ModelSpec s;
  s.uq_method = "flipout";
  s.architecture = "cnn";
  EXPECT_FALSE(NativeTrainer::supports(s));
  s.uq_method = "mc-dropout";
  s.front_end = "spectrogram";
  EXPECT_FALSE(NativeTrainer::supports(s));
  const Case c{"gap_cnn", "cnn", "gap", {8, 6}, {7, 4}, {}, 4, 3, 45, 3};
  auto tensors = randomTensors(c);
  tensors["conv1.weight"] = torch::zeros({6, 8, 5});
  const auto made = NativeTrainer::create(specOf(c), c.channels, c.window, c.classes, live(tensors),
                                          NativeTrainingSetup{});
  ASSERT_FALSE(made.ok());
  EXPECT_EQ(made.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(made.status().message().find("conv1.weight"), std::string::npos) << made.status();
}

}  // namespace
}  // namespace regolith::classifier
