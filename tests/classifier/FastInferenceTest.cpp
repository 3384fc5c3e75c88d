// The fast path's two ways of computing a convolution must agree: the block transform is an
// exact rewriting of the direct product (up to FP32 rounding), dropout masks included.
#include <gtest/gtest.h>

#include <algorithm>
#include <random>
#include <thread>

#include "regolith/classifier/FastInference.h"

namespace regolith::classifier {
namespace {

struct Shape {
  int channels, window, classes;
  std::vector<int> filters, kernels;
  int pool;
  std::vector<int> lstm_units = {};  // a cnn-lstm when not empty
};

// Random weights for a CNN with batch-norm statistics away from the identity.
NamedTensors randomCnn(const Shape& s, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0, 1);
  std::uniform_real_distribution<float> positive(0.5f, 2.f);
  NamedTensors w;
  const auto fill = [&](const std::string& name, std::vector<std::int64_t> shape, float scale,
                        bool is_positive = false) {
    NamedTensor t{shape, {}};
    std::int64_t size = 1;
    for (auto d : shape) size *= d;
    for (std::int64_t i = 0; i < size; ++i)
      t.values.push_back(is_positive ? positive(rng) : scale * n(rng));
    w[name] = std::move(t);
  };
  int in = s.channels, length = s.window;
  for (std::size_t b = 0; b < s.filters.size(); ++b) {
    const int out = s.filters[b];
    const std::string c = "conv" + std::to_string(b) + ".", bn = "bn" + std::to_string(b) + ".";
    fill(c + "weight", {out, in, s.kernels[b]}, 1.f / std::sqrt(float(in * s.kernels[b])));
    fill(c + "bias", {out}, 0.1f);
    fill(bn + "weight", {out}, 0, true);
    fill(bn + "bias", {out}, 0.2f);
    fill(bn + "running_mean", {out}, 0.1f);
    fill(bn + "running_var", {out}, 0, true);
    in = out;
    length = (s.pool > 1 && length >= s.pool) ? length / s.pool : length;
  }
  for (std::size_t l = 0; l < s.lstm_units.size(); ++l) {
    const int u = s.lstm_units[l];
    const std::string p = "lstm" + std::to_string(l) + ".";
    fill(p + "weight_ih_l0", {4 * u, in}, 1.f / std::sqrt(float(in)));
    fill(p + "weight_hh_l0", {4 * u, u}, 1.f / std::sqrt(float(u)));
    fill(p + "bias_ih_l0", {4 * u}, 0.1f);
    fill(p + "bias_hh_l0", {4 * u}, 0.1f);
    in = u, length = 1;
  }
  fill("head.weight", {s.classes, in * length}, 2.f / std::sqrt(float(in * length)));
  fill("head.bias", {s.classes}, 0.1f);
  return w;
}

ModelSpec cnnSpec(const Shape& s, const std::string& uq) {
  ModelSpec spec;
  spec.architecture = s.lstm_units.empty() ? "cnn" : "cnn-lstm";
  spec.lstm_units = s.lstm_units;
  spec.filters = s.filters;
  spec.kernels = s.kernels;
  spec.pool = s.pool;
  spec.head = "flatten";
  spec.dropout_at = "conv";
  spec.uq_method = uq;
  spec.dropout = 0.3f;
  spec.temperature = 0.5f;  // sharpens the softmax, so logit errors show
  return spec;
}

// `count` windows of shape `s`, every sample N(0, 1).
std::vector<float> randomWindows(int count, const Shape& s, unsigned seed) {
  std::mt19937 rng(seed);
  std::normal_distribution<float> n(0, 1);
  std::vector<float> x(static_cast<std::size_t>(count) * s.channels * s.window);
  for (auto& v : x) v = n(rng);
  return x;
}

std::vector<float> predictAll(const FastNetwork& net, const std::vector<float>& x, int count,
                              int passes, int classes) {
  std::vector<float> probabilities(static_cast<std::size_t>(passes) * count * classes);
  std::uint64_t rng = 42;
  net.predict(x.data(), count, passes, rng, probabilities.data());
  return probabilities;
}

class BlockTransform : public ::testing::TestWithParam<Shape> {};

TEST_P(BlockTransform, EqualsTheDirectProductWithTheSameDropoutMasks) {
  const Shape s = GetParam();
  const auto weights = randomCnn(s, 3);
  const int count = 11;  // several chunks of 20 rows when passes > 1
  const auto x = randomWindows(count, s, 9);
  for (const std::string uq : {"none", "mc-dropout"}) {
    SCOPED_TRACE(uq);
    const auto spec = cnnSpec(s, uq);
    auto direct = FastNetwork::create(spec, s.channels, s.window, s.classes, weights,
                                      FastOptions{ConvAlgorithm::kDirect});
    auto transform = FastNetwork::create(spec, s.channels, s.window, s.classes, weights,
                                         FastOptions{ConvAlgorithm::kBlockTransform});
    ASSERT_TRUE(direct.ok()) << direct.status();
    ASSERT_TRUE(transform.ok()) << transform.status();
    for (int b : direct->transformBlocks()) EXPECT_EQ(b, 0);
    for (int b : transform->transformBlocks()) EXPECT_GT(b, 0);
    const int passes = uq == "none" ? 1 : 4;
    const auto expected = predictAll(*direct, x, count, passes, s.classes);
    const auto got = predictAll(*transform, x, count, passes, s.classes);
    float worst = 0, spread = 0;
    for (std::size_t i = 0; i < got.size(); ++i) {
      worst = std::max(worst, std::abs(got[i] - expected[i]));
      spread = std::max(spread, std::abs(expected[i] - expected[0]));
    }
    EXPECT_LT(worst, 2e-5f);
    EXPECT_GT(spread, 0.1f);  // the outputs are not all the same, so the comparison means something
  }
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, BlockTransform,
    ::testing::Values(Shape{6, 400, 3, {16, 63, 102}, {6, 5, 11}, 2},  // the paper's CNN
                      Shape{4, 61, 3, {6, 7, 5}, {6, 5, 3}, 3},        // even and odd kernels
                      Shape{3, 37, 2, {5}, {9}, 1},  // length not a block multiple
                      Shape{2, 5, 2, {3}, {8}, 1}),  // kernel longer than the rows
    [](const auto& info) {
      std::string name = "window" + std::to_string(info.param.window) + "_k";
      for (int k : info.param.kernels) name += std::to_string(k);
      return name;
    });

TEST(BlockTransform, ChosenForLongKernelsOnWideLayersOnly) {
  const Shape paper{6, 400, 3, {16, 63, 102}, {6, 5, 11}, 2};
  auto net = FastNetwork::create(cnnSpec(paper, "mc-dropout"), 6, 400, 3, randomCnn(paper, 1));
  ASSERT_TRUE(net.ok());
  const auto blocks = net->transformBlocks();
  ASSERT_EQ(blocks.size(), 3u);
  EXPECT_EQ(blocks[0], 0);  // 6 channels in: the direct product is cheaper
  EXPECT_GT(blocks[2], 0);  // 63 -> 102 with k = 11: about 3x fewer multiply-adds
  const Shape narrow{4, 61, 3, {6, 7, 5}, {6, 5, 3}, 3};
  auto small = FastNetwork::create(cnnSpec(narrow, "none"), 4, 61, 3, randomCnn(narrow, 1));
  ASSERT_TRUE(small.ok());
  for (int b : small->transformBlocks()) EXPECT_EQ(b, 0);
  // ReducedPrecision's transformed CNN on Vulpi's windows (10 channels x 85): its k = 11 layer
  // takes the transform in int16 too, where the direct product's multiply-adds cost half.
  const Shape vulpi{10, 85, 4, {32, 96}, {5, 11}, 2};
  FastOptions int16;
  int16.precision = InferencePrecision::kInt16;
  auto transformed =
      FastNetwork::create(cnnSpec(vulpi, "mc-dropout"), 10, 85, 4, randomCnn(vulpi, 1), int16);
  ASSERT_TRUE(transformed.ok());
  if (transformed->precision() == InferencePrecision::kInt16) {
    EXPECT_GT(transformed->transformBlocks()[1], 0);
  }
}

// Studies compare runs across threads and processes bit for bit: a prediction must not depend
// on what the thread predicted before (its scratch buffers' history) or on which thread runs it.
TEST(FastNetwork, PredictionsAreBitIdenticalWhateverRanBeforeAndWherever) {
  const Shape s{6, 120, 3, {8, 24}, {5, 11}, 2, {}};
  auto net = FastNetwork::create(cnnSpec(s, "mc-dropout"), 6, 120, 3, randomCnn(s, 2));
  ASSERT_TRUE(net.ok());
  const auto small = randomWindows(3, s, 3), large = randomWindows(40, s, 4);
  const auto first = predictAll(*net, small, 3, 7, 3);
  predictAll(*net, large, 40, 7, 3);  // grows every buffer
  EXPECT_EQ(predictAll(*net, small, 3, 7, 3), first);
  std::vector<float> elsewhere;
  std::thread([&] { elsewhere = predictAll(*net, small, 3, 7, 3); }).join();  // fresh buffers
  EXPECT_EQ(elsewhere, first);
}

class Int16 : public ::testing::TestWithParam<Shape> {};

// 16-bit products (the convolutions' and the recurrent one) keep 13-15 bits per operand: over
// every window and pass the probabilities stay within a few 1e-3 of FP32's, and every pass
// picks the same class.
TEST_P(Int16, ProductsStayWithinTheGuardOfFp32) {
  const Shape s = GetParam();
  const auto weights = randomCnn(s, 4);
  const int count = 13, passes = 5;
  const auto x = randomWindows(count, s, 11);
  const auto spec = cnnSpec(s, "mc-dropout");
  auto fp32 = FastNetwork::create(spec, s.channels, s.window, s.classes, weights);
  FastOptions o;
  o.precision = InferencePrecision::kInt16;
  auto int16 = FastNetwork::create(spec, s.channels, s.window, s.classes, weights, o);
  ASSERT_TRUE(fp32.ok() && int16.ok());
  EXPECT_EQ(fp32->precision(), InferencePrecision::kFp32);
  if (int16->precision() != InferencePrecision::kInt16) {
    GTEST_SKIP() << "this build's vector unit has no 16-bit multiply-add";
  }
  if (s.filters.size() == 3) {  // the paper's CNN covers both algorithms in int16
    const auto blocks = int16->transformBlocks();
    EXPECT_EQ(blocks[1], 0);
    EXPECT_GT(blocks[2], 0);
  }
  const auto expected = predictAll(*fp32, x, count, passes, s.classes);
  const auto got = predictAll(*int16, x, count, passes, s.classes);
  float worst = 0;
  double squares = 0;
  int same_class = 0;
  for (std::size_t row = 0; row < got.size() / s.classes; ++row) {
    const float* e = expected.data() + row * s.classes;
    const float* g = got.data() + row * s.classes;
    for (int k = 0; k < s.classes; ++k) {
      worst = std::max(worst, std::abs(e[k] - g[k]));
      squares += (e[k] - g[k]) * (e[k] - g[k]);
    }
    same_class += std::max_element(e, e + s.classes) - e == std::max_element(g, g + s.classes) - g;
  }
  // Measured: worst 5e-5 - 1.6e-3 (the paper's CNN, whose 5 100 features the head sums), RMS
  // 1.3e-5 - 1.3e-4; #20's guard is 1e-2.
  EXPECT_LT(worst, 4e-3f);
  EXPECT_LT(std::sqrt(squares / got.size()), 3e-4);
  EXPECT_GT(worst, 0.f);  // it did run in another precision
  EXPECT_EQ(same_class, static_cast<int>(got.size() / s.classes));
}

// The int32 sums are sized for the worst input, not a typical one: weights all of one sign
// (their L1 norm as large as it gets for their largest value) against inputs all at the top of
// their range make every product as large as it can be, and must still not wrap around.
TEST(Int16Sums, CannotOverflowOnTheLargestInputs) {
  const Shape s{16, 64, 3, {24}, {11}, 2};  // 176 products per sum
  auto weights = randomCnn(s, 5);
  for (float& w : weights.at("conv0.weight").values) w = 0.05f;
  const std::vector<float> x(static_cast<std::size_t>(2) * s.channels * s.window, 2.5f);
  const auto spec = cnnSpec(s, "none");
  FastOptions o;
  o.precision = InferencePrecision::kInt16;
  auto fp32 = FastNetwork::create(spec, s.channels, s.window, s.classes, weights);
  auto int16 = FastNetwork::create(spec, s.channels, s.window, s.classes, weights, o);
  ASSERT_TRUE(fp32.ok() && int16.ok());
  if (int16->precision() != InferencePrecision::kInt16) GTEST_SKIP() << "no 16-bit multiply-add";
  const auto expected = predictAll(*fp32, x, 2, 1, s.classes);
  const auto got = predictAll(*int16, x, 2, 1, s.classes);
  for (std::size_t i = 0; i < got.size(); ++i) EXPECT_NEAR(got[i], expected[i], 1e-3) << i;
}

INSTANTIATE_TEST_SUITE_P(
    Shapes, Int16,
    ::testing::Values(Shape{6, 400, 3, {26}, {9}, 4, {67}},  // the paper's CNN-LSTM, shorter
                      Shape{4, 61, 4, {6}, {5}, 1, {9, 5}},  // two layers, odd units
                      Shape{3, 40, 2, {4}, {3}, 2, {16}},    // units a multiple of the lanes
                      // The paper's CNN: a direct k 6, a direct k 5 and a transformed k 11 layer
                      // with 16 / 63 / 102 filters (whole, partial and 3 + 2 register blocks).
                      Shape{6, 400, 5, {16, 63, 102}, {6, 5, 11}, 2},
                      Shape{5, 37, 3, {9, 33}, {7, 4}, 3}),  // odd widths and depths, 1 + 5 blocks
    [](const auto& info) {
      std::string name = info.param.lstm_units.empty() ? "cnn" : "lstm";
      for (int u : info.param.lstm_units) name += "_" + std::to_string(u);
      for (int f : info.param.filters) name += "_f" + std::to_string(f);
      return name;
    });

}  // namespace

}  // namespace regolith::classifier
