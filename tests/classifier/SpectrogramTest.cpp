// The spectrogram front end (ModelSpec.h, kFrontEnds): checked and kept like every spec field,
// the same numbers on the fast path as in the LibTorch modules, and a network that learns
// from it.
#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <yaml-cpp/yaml.h>

#include <cctype>
#include <cmath>
#include <random>

#include "FastPathChecks.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {
namespace {

// Two classes of the same amplitude that differ only in frequency: class 1 vibrates at 3x
// class 0's rate, every window at a random phase and gain, on every channel.
WindowBatch toneBatch(int count, int channels, int window, unsigned seed) {
  std::mt19937 rng(seed);
  std::uniform_real_distribution<float> phase(0, 6.283f), gain(0.7f, 1.4f);
  std::normal_distribution<float> noise(0, 0.2f);
  WindowBatch b;
  b.count = count, b.channels = channels, b.window = window;
  b.data.resize(static_cast<std::size_t>(count) * channels * window);
  for (int i = 0; i < count; ++i) {
    const int label = i % 2;
    b.labels.push_back(label);
    const float omega = label == 1 ? 1.5f : 0.5f, phi = phase(rng), g = gain(rng);
    for (int c = 0; c < channels; ++c) {
      for (int t = 0; t < window; ++t) {
        b.window_data(i)[c * window + t] = g * std::sin(omega * t + phi + c) + noise(rng);
      }
    }
  }
  return b;
}

ModelSpec spectrogramSpec(const std::string& architecture, int frame, int hop,
                          const std::string& front_end = "spectrogram") {
  ModelSpec s;
  s.architecture = architecture;
  s.front_end = front_end;
  s.spectrogram_frame = frame;
  s.spectrogram_hop = hop;
  s.filters = {6, 5};
  s.kernels = {3, 2};  // odd and even: asymmetric "same" padding over the frames
  s.pool = 2;
  s.lstm_units = {7};
  s.spectrogram_filters = {5, 4};
  s.spectrogram_kernels = {2, 3};
  return s;
}

TEST(Spectrogram, SpecIsCheckedKeptAndCounted) {
  ModelSpec s = spectrogramSpec("cnn", 16, 4);
  EXPECT_TRUE(validateModelSpec(s, 3, 61, 2).ok());
  EXPECT_EQ(spectrogramShape(s, 61).bins, 9);
  EXPECT_EQ(spectrogramShape(s, 61).frames, 12);  // (61 - 16) / 4 + 1

  const auto message = [&](const ModelSpec& bad, int window) {
    const auto status = validateModelSpec(bad, 3, window, 2);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    return std::string(status.message());
  };
  EXPECT_THAT(message(s, 12), ::testing::HasSubstr("spectrogram_frame (16 samples) is longer "
                                                   "than the window (12 samples)"));
  ModelSpec lstm = spectrogramSpec("lstm", 16, 4);
  EXPECT_THAT(message(lstm, 61), ::testing::HasSubstr("only cnn and cnn-lstm"));
  ModelSpec hop = spectrogramSpec("cnn", 16, 0);
  EXPECT_THAT(message(hop, 61), ::testing::HasSubstr("spectrogram_hop (0)"));
  ModelSpec name = s;
  name.front_end = "wavelet";
  EXPECT_THAT(message(name, 61), ::testing::HasSubstr("front_end 'wavelet'"));
  ModelSpec flatten = spectrogramSpec("cnn", 16, 4, "raw+spectrogram");
  flatten.head = "flatten";
  EXPECT_THAT(message(flatten, 61), ::testing::HasSubstr("only cnn with the gap head"));
  ModelSpec unpaired = spectrogramSpec("cnn", 16, 4, "raw+spectrogram");
  unpaired.spectrogram_kernels = {3};
  EXPECT_THAT(message(unpaired, 61), ::testing::HasSubstr("spectrogram_kernels: one per"));

  // Written and read back; a bundle without the keys predates them: raw samples.
  YAML::Emitter out;
  writeModelSpec(out, s);
  auto back = readModelSpec(YAML::Load(out.c_str()), "bundle.yaml");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->front_end, "spectrogram");
  EXPECT_EQ(back->spectrogram_frame, 16);
  EXPECT_EQ(back->spectrogram_hop, 4);
  ModelSpec both = spectrogramSpec("cnn", 16, 4, "raw+spectrogram");
  both.spectrogram_filters = {9};
  both.spectrogram_kernels = {5};
  YAML::Emitter both_out;
  writeModelSpec(both_out, both);
  auto both_back = readModelSpec(YAML::Load(both_out.c_str()), "bundle.yaml");
  ASSERT_TRUE(both_back.ok()) << both_back.status();
  EXPECT_EQ(both_back->front_end, "raw+spectrogram");
  EXPECT_EQ(both_back->spectrogram_filters, std::vector<int>{9});
  EXPECT_EQ(both_back->spectrogram_kernels, std::vector<int>{5});
  // A raw network's bundle says nothing about frames it does not have.
  YAML::Emitter raw_out;
  writeModelSpec(raw_out, ModelSpec{});
  EXPECT_EQ(std::string(raw_out.c_str()).find("spectrogram"), std::string::npos);
  auto legacy = readModelSpec(YAML::Load("{architecture: cnn, uq_method: none}"), "old.yaml");
  ASSERT_TRUE(legacy.ok());
  EXPECT_EQ(legacy->front_end, "raw");

  // 2 channels x 10 samples, frames of 4 every 2: 4 frames of 3 bins. DFT 2 x 3 x 4 per frame
  // and channel = 192; conv 4 filters x 6 inputs x k3 x 4 frames = 288; dense 4 x 2 = 8.
  ModelSpec count;
  count.front_end = "spectrogram";
  count.spectrogram_frame = 4;
  count.spectrogram_hop = 2;
  count.filters = {4};
  count.kernels = {3};
  count.pool = 1;
  count.head = "gap";
  EXPECT_DOUBLE_EQ(multiplyAddsPerPass(count, 2, 10, 2), 192 + 288 + 8);
  // Both stacks: the DFT; conv 4 x 2 x k3 x 10 samples = 240; the spectrogram stack's
  // 5 x 6 x k2 x 4 frames = 240; dense (4 + 5) x 2 = 18.
  count.front_end = "raw+spectrogram";
  count.spectrogram_filters = {5};
  count.spectrogram_kernels = {2};
  EXPECT_DOUBLE_EQ(multiplyAddsPerPass(count, 2, 10, 2), 192 + 240 + 240 + 18);
}

// (architecture, front end)
class SpectrogramFastPath : public ::testing::TestWithParam<std::pair<std::string, std::string>> {};

TEST_P(SpectrogramFastPath, MatchesLibTorchModules) {
  // Even and odd frames; hops that leave samples over at the end of the window.
  for (const auto& [frame, hop] : std::vector<std::pair<int, int>>{{16, 4}, {15, 7}}) {
    for (const std::string uq : {"none", "mc-dropout"}) {
      SCOPED_TRACE(uq + " frame " + std::to_string(frame));
      ModelSpec s = spectrogramSpec(GetParam().first, frame, hop, GetParam().second);
      s.uq_method = uq;
      s.dropout = 0.f;  // with p = 0 the stochastic passes must equal the deterministic net
      s.mc_samples = 3;
      s.temperature = 0.5f;  // sharpens the softmax, so logit errors show
      auto model = TerrainClassifier::create(s, 4, 61, 2, 5);
      ASSERT_TRUE(model.ok()) << model.status();
      TrainOptions o;  // two epochs: batch-norm statistics away from the identity
      o.epochs = 2;
      o.learning_rate = 1e-2;
      o.fit_temperature = false;
      ASSERT_TRUE(model->train(toneBatch(40, 4, 61, 1), toneBatch(8, 4, 61, 2), o).ok());
      ASSERT_TRUE(model->usesFastInference());
      const auto test = toneBatch(11, 4, 61, 3);  // two chunks of 20 rows with 3 passes
      auto fast = model->predict(test);
      model->setFastInference(false);
      auto slow = model->predict(test);
      ASSERT_TRUE(fast.ok() && slow.ok());
      const float diff =
          (fast->mean_probabilities - slow->mean_probabilities).cwiseAbs().maxCoeff();
      EXPECT_LT(diff, 1e-4f);
      const float spread =
          (slow->mean_probabilities.col(0).array() - slow->mean_probabilities(0, 0))
              .abs()
              .maxCoeff();
      EXPECT_GT(spread, 1e-3f) << "every window gave the same output: the comparison is empty";
    }
  }
}

// Dropout on: the fast path's passes must spread and average as the LibTorch modules' do (the
// masks differ, so statistically: 400 passes).
TEST_P(SpectrogramFastPath, DropoutPassesSpreadLikeLibTorch) {
  ModelSpec s = spectrogramSpec(GetParam().first, 16, 4, GetParam().second);
  s.dropout = 0.3f;
  s.mc_samples = 400;
  auto model = TerrainClassifier::create(s, 3, 61, 2, 5);
  ASSERT_TRUE(model.ok()) << model.status();
  expectPassesSpreadLikeLibTorch(*model, toneBatch(4, 3, 61, 3));
}

INSTANTIATE_TEST_SUITE_P(
    ConvModels, SpectrogramFastPath,
    ::testing::Values(std::pair<std::string, std::string>{"cnn", "spectrogram"},
                      std::pair<std::string, std::string>{"cnn-lstm", "spectrogram"},
                      std::pair<std::string, std::string>{"cnn", "raw+spectrogram"}),
    [](const auto& info) {
      std::string name = info.param.first + "_" + info.param.second;
      for (auto& c : name) c = std::isalnum(static_cast<unsigned char>(c)) ? c : '_';
      return name;
    });

TEST(Spectrogram, LearnsTerrainsThatDifferOnlyInFrequency) {
  for (const std::string front_end : {"spectrogram", "raw+spectrogram"}) {
    SCOPED_TRACE(front_end);
    ModelSpec s = spectrogramSpec("cnn", 16, 4, front_end);
    s.filters = {16, 16};
    s.pool = 1;
    s.uq_method = "mc-dropout";
    s.dropout = 0.2f;
    auto model = TerrainClassifier::create(s, 2, 64, 2, 3);
    ASSERT_TRUE(model.ok()) << model.status();
    TrainOptions o;
    o.epochs = 8;
    o.learning_rate = 3e-3;
    auto report = model->train(toneBatch(160, 2, 64, 11), toneBatch(40, 2, 64, 12), o);
    ASSERT_TRUE(report.ok()) << report.status();
    const auto test = toneBatch(60, 2, 64, 13);
    auto p = model->predict(test);
    ASSERT_TRUE(p.ok()) << p.status();
    int right = 0;
    for (int i = 0; i < test.count; ++i) {
      Eigen::Index k;
      p->mean_probabilities.row(i).maxCoeff(&k);
      right += static_cast<int>(k) == test.labels[i];
    }
    EXPECT_GE(right, 57) << "of 60 windows";
    EXPECT_GT(p->pass_spread.maxCoeff(), 0) << "the MC dropout passes are identical";
  }
}

// An ensemble whose members read different front ends: each member is built, checked, counted,
// kept and run on the fast path with its own front end.
TEST(Spectrogram, EnsembleMembersCanReadDifferentFrontEnds) {
  ModelSpec s = spectrogramSpec("cnn", 16, 4, "raw");
  s.uq_method = "ensemble";
  s.ensemble_members = 3;
  s.member_uq = "mc-dropout";
  s.member_front_ends = {"raw", "raw+spectrogram", "spectrogram"};
  ASSERT_TRUE(validateModelSpec(s, 3, 61, 2).ok());
  EXPECT_EQ(memberSpec(s, 1).front_end, "raw+spectrogram");
  EXPECT_EQ(memberSpec(s, 1).uq_method, "mc-dropout");
  EXPECT_TRUE(readsSpectrogram(s));

  const auto message = [&](const ModelSpec& bad) {
    const auto status = validateModelSpec(bad, 3, 61, 2);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument);
    return std::string(status.message());
  };
  ModelSpec short_list = s;
  short_list.member_front_ends.pop_back();
  EXPECT_THAT(message(short_list), ::testing::HasSubstr("one per ensemble member (3), got 2"));
  ModelSpec alone = s;  // one network: the members' list does not apply
  alone.uq_method = "mc-dropout";
  alone.front_end = "raw";
  EXPECT_TRUE(validateModelSpec(alone, 3, 61, 2).ok());
  EXPECT_FALSE(readsSpectrogram(alone));
  EXPECT_EQ(memberSpec(alone, 1).front_end, "raw");
  ModelSpec unknown = s;
  unknown.member_front_ends[2] = "wavelet";
  EXPECT_THAT(message(unknown), ::testing::HasSubstr("member_front_ends[2]: front_end 'wavelet'"));
  ModelSpec flatten = s;
  flatten.head = "flatten";
  EXPECT_THAT(message(flatten), ::testing::HasSubstr("member_front_ends[1]: front_end "
                                                     "raw+spectrogram: only cnn with the gap"));

  // Kept in the bundle, with the spectrogram settings although the base front end is raw.
  YAML::Emitter out;
  writeModelSpec(out, s);
  auto back = readModelSpec(YAML::Load(out.c_str()), "bundle.yaml");
  ASSERT_TRUE(back.ok()) << back.status();
  EXPECT_EQ(back->member_front_ends, s.member_front_ends);
  EXPECT_EQ(back->spectrogram_frame, 16);
  EXPECT_EQ(back->spectrogram_filters, s.spectrogram_filters);
  // A pass costs the mean of the members' passes.
  double sum = 0;
  for (int e = 0; e < 3; ++e) sum += multiplyAddsPerPass(memberSpec(s, e), 3, 61, 2);
  EXPECT_DOUBLE_EQ(multiplyAddsPerPass(s, 3, 61, 2), sum / 3);
  EXPECT_NE(multiplyAddsPerPass(s, 3, 61, 2), multiplyAddsPerPass(memberSpec(s, 0), 3, 61, 2));
  YAML::Emitter alone_out;  // nor is it kept for one network
  writeModelSpec(alone_out, alone);
  EXPECT_EQ(std::string(alone_out.c_str()).find("member_front_ends"), std::string::npos);

  // Trained, saved and loaded; the fast path runs each member on its own front end.
  s.dropout = 0.f;
  s.mc_samples = 3;
  auto model = TerrainClassifier::create(s, 3, 61, 2, 5);
  ASSERT_TRUE(model.ok()) << model.status();
  TrainOptions o;
  o.epochs = 2;
  o.learning_rate = 1e-2;
  ASSERT_TRUE(model->train(toneBatch(40, 3, 61, 1), toneBatch(8, 3, 61, 2), o).ok());
  ASSERT_TRUE(model->usesFastInference());
  const auto path = ::testing::TempDir() + "/mixed_members.pt";
  ASSERT_TRUE(model->save(path).ok());
  ModelSpec trained = s;
  trained.temperature = model->spec().temperature;
  auto loaded = TerrainClassifier::load(path, trained, 3, 61, 2);
  ASSERT_TRUE(loaded.ok()) << loaded.status();
  ModelSpec all_raw = trained;
  all_raw.member_front_ends.clear();
  EXPECT_FALSE(TerrainClassifier::load(path, all_raw, 3, 61, 2).ok())
      << "weights of mixed members loaded into raw ones";
  const auto test = toneBatch(11, 3, 61, 3);
  auto fast = loaded->predict(test);
  loaded->setFastInference(false);
  auto slow = loaded->predict(test);
  ASSERT_TRUE(fast.ok() && slow.ok());
  EXPECT_EQ(fast->mc_samples, 9);
  EXPECT_LT((fast->mean_probabilities - slow->mean_probabilities).cwiseAbs().maxCoeff(), 1e-4f);
  EXPECT_GT(slow->pass_spread.maxCoeff(), 1e-3f) << "the members agree: the check is empty";
}

}  // namespace
}  // namespace regolith::classifier
