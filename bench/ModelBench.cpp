// The paper's two best models, M = 10 passes in one batch, one thread: latency per window and
// effective GFLOP/s (nominal FLOPs of 10 full passes / time, which is what a plain
// implementation computes; the fast path does fewer because layers before the first dropout
// run once), through the fast path and through the LibTorch modules; plus training throughput.
// Run: build/bench/bench_models [--benchmark_filter=...]; figures in the README.
#include <benchmark/benchmark.h>

#include <random>

#include "absl/strings/str_cat.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith {
namespace {

constexpr int kImuChannels = 6, kClasses = 2, kPasses = 10;

classifier::ModelSpec paperModel(int which, int& window) {
  classifier::ModelSpec s;
  s.uq_method = "mc-dropout";
  s.mc_samples = kPasses;
  if (which == 0) {  // CNN-LSTM + MC dropout, IMU window 1000
    s.architecture = "cnn-lstm";
    s.filters = {26};
    s.kernels = {9};
    s.pool = 4;
    s.lstm_units = {67};
    window = 1000;
  } else {  // CNN + MC dropout, IMU window 400
    s.architecture = "cnn";
    s.filters = {16, 63, 102};
    s.kernels = {6, 5, 11};
    s.pool = 2;
    window = 400;
  }
  return s;
}

std::vector<float> randomWindows(int count, int window) {
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0, 1);
  std::vector<float> x(static_cast<std::size_t>(count) * kImuChannels * window);
  for (auto& v : x) v = n(rng);
  return x;
}

// Args: model (0 CNN-LSTM, 1 CNN), path (0 fast, 1 LibTorch, 2 fast in int16, 3 fast in
// bf16), windows per call.
void BM_PaperModelInference(benchmark::State& state) {
  classifier::setLibTorchThreads(1);
  int window = 0;
  const auto spec = paperModel(static_cast<int>(state.range(0)), window);
  auto model = *classifier::TerrainClassifier::create(spec, kImuChannels, window, kClasses, 1);
  model.setFastInference(state.range(1) != 1);
  const char* precision[] = {"fp32", "fp32", "int16", "bf16"};
  if (state.range(1) >= 2 && !model.setInferencePrecision(precision[state.range(1)]).ok()) {
    state.SkipWithError("precision refused");
    return;
  }
  const int windows = static_cast<int>(state.range(2));
  const auto x = randomWindows(windows, window);
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(x.data(), windows, kPasses));
  const double flops = 2.0 * kPasses *
                       classifier::multiplyAddsPerPass(spec, kImuChannels, window, kClasses) *
                       windows;
  state.counters["ms_per_window"] = benchmark::Counter(
      windows * 1e-3, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  state.counters["GFLOP/s"] =
      benchmark::Counter(flops * 1e-9, benchmark::Counter::kIsIterationInvariantRate);
  state.counters["windows/s"] =
      benchmark::Counter(windows, benchmark::Counter::kIsIterationInvariantRate);
  const char* path[] = {" fast", " libtorch", " fast ", " fast "};
  state.SetLabel(std::string(spec.architecture) + path[state.range(1)] +
                 (state.range(1) >= 2 ? model.inferencePrecision() : ""));
}
BENCHMARK(BM_PaperModelInference)
    ->ArgsProduct({{0, 1}, {0, 1, 2, 3}, {1, 32}})
    ->ArgNames({"model", "path", "windows"})
    ->Unit(benchmark::kMillisecond)
    ->MinTime(1.0);

// One epoch over 256 windows, batch 32, Adam, one thread: training windows/s (class-weighted
// loss and gradient clipping on, as `regolith train` runs). Args: model (0 CNN-LSTM, 1 CNN),
// trainer (0 native, 1 LibTorch's autograd, 2 native with BF16 conv products).
void BM_PaperModelTraining(benchmark::State& state) {
  classifier::setLibTorchThreads(1);
  int window = 0;
  const auto spec = paperModel(static_cast<int>(state.range(0)), window);
  auto model = *classifier::TerrainClassifier::create(spec, kImuChannels, window, kClasses, 1);
  classifier::WindowBatch train;
  train.count = 256, train.channels = kImuChannels, train.window = window;
  const auto x = randomWindows(train.count, window);
  train.data.assign(x.begin(), x.end());
  for (int i = 0; i < train.count; ++i) train.labels.push_back(i % 2);
  classifier::TrainOptions o;
  o.epochs = 1;
  o.fit_temperature = false;
  o.threads = 1;
  o.trainer = state.range(1) == 1 ? "libtorch" : "native";
  if (state.range(1) == 2) o.training_precision = "bf16";
  // A token validation part: early stopping needs one, and the Python side validates nothing.
  classifier::WindowBatch validation;
  validation.count = 2, validation.channels = kImuChannels, validation.window = window;
  validation.data.assign(x.begin(), x.begin() + 2 * kImuChannels * window);
  validation.labels = {0, 1};
  for (auto _ : state) {
    auto report = model.train(train, validation, o);
    if (!report.ok()) {
      state.SkipWithError(std::string(report.status().message()).c_str());
      return;
    }
  }
  state.counters["train_windows/s"] =
      benchmark::Counter(train.count, benchmark::Counter::kIsIterationInvariantRate);
  state.SetLabel(std::string(spec.architecture) + " " + o.trainer + " " + o.training_precision);
}
BENCHMARK(BM_PaperModelTraining)
    ->ArgsProduct({{0, 1}, {0, 1, 2}})
    ->ArgNames({"model", "trainer"})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2);

// The novelty model's feature pass (TerrainClassifier::features: one pass without dropout)
// beside the MC-10 prediction it accompanies, for one member of the default network on the
// demo's inputs (18 channels x 400 samples). Args: 0 prediction (fast path), 1 features on the
// fast path, 2 features through the LibTorch modules (as before session 14); windows.
void BM_DefaultNetworkFeaturePass(benchmark::State& state) {
  classifier::setLibTorchThreads(1);
  classifier::ModelSpec spec;
  spec.architecture = "cnn";
  spec.filters = {32, 32};
  spec.kernels = {7, 7};
  spec.pool = 4;
  spec.head = "gap";
  spec.dropout_at = "block";
  spec.dropout = 0.3;
  spec.uq_method = "mc-dropout";
  spec.mc_samples = kPasses;
  constexpr int kChannels = 18, kWindow = 400;
  auto model = *classifier::TerrainClassifier::create(spec, kChannels, kWindow, kClasses, 1);
  const int windows = static_cast<int>(state.range(1));
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0, 1);
  std::vector<float> x(static_cast<std::size_t>(windows) * kChannels * kWindow);
  for (auto& v : x) v = n(rng);
  for (auto _ : state) {
    if (state.range(0) == 0) {
      benchmark::DoNotOptimize(model.predict(x.data(), windows, kPasses));
    } else if (state.range(0) == 2) {
      model.setFastInference(false);
      benchmark::DoNotOptimize(model.features(x.data(), windows));
      model.setFastInference(true);
    } else {
      benchmark::DoNotOptimize(model.features(x.data(), windows));
    }
  }
  state.counters["ms_per_window"] = benchmark::Counter(
      windows * 1e-3, benchmark::Counter::kIsIterationInvariantRate | benchmark::Counter::kInvert);
  const char* labels[] = {"MC-10 prediction (fast path)", "feature pass (fast path)",
                          "feature pass (LibTorch)"};
  state.SetLabel(labels[state.range(0)]);
}
BENCHMARK(BM_DefaultNetworkFeaturePass)
    ->ArgsProduct({{0, 1, 2}, {1, 32}})
    ->ArgNames({"features", "windows"})
    ->Unit(benchmark::kMillisecond);

// The front ends (ModelSpec.h) on the fast path, MC-10, one window at a time: the defaults'
// conv blocks on the samples, the spectrogram recipe (64/64, k 3/3, no pooling), and both.
// Shapes: 0 = Vulpi's 10 channels x 2 s at 50 Hz (0.64-s frames: 32 samples every 8);
// 1 = the demo's 18 channels x 2 s at 200 Hz (128 every 32).
void BM_FrontEnds(benchmark::State& state) {
  const char* front_ends[] = {"raw", "spectrogram", "raw+spectrogram"};
  const std::string front_end = front_ends[state.range(0)];
  const bool high_rate = state.range(1) == 1;
  const int channels = high_rate ? 18 : 10, window = high_rate ? 400 : 100;
  classifier::ModelSpec spec;     // a member of the defaults: cnn 32/32 k 7/7 pool 4, gap
  spec.uq_method = "mc-dropout";  // one network, so that the front ends compare alone
  spec.mc_samples = kPasses;
  spec.front_end = front_end;
  spec.spectrogram_frame = high_rate ? 128 : 32;
  spec.spectrogram_hop = high_rate ? 32 : 8;
  if (front_end == "spectrogram") {
    spec.filters = {64, 64};
    spec.kernels = {3, 3};
    spec.pool = 1;
  }
  auto model = *classifier::TerrainClassifier::create(spec, channels, window, kClasses, 1);
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0, 1);
  std::vector<float> x(static_cast<std::size_t>(channels) * window);
  for (auto& v : x) v = n(rng);
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(x.data(), 1, kPasses));
  state.counters["MFLOP_per_window"] =
      2e-6 * kPasses * classifier::multiplyAddsPerPass(spec, channels, window, kClasses);
  state.SetLabel(front_end + (high_rate ? ", 18 ch x 400" : ", 10 ch x 100"));
}
BENCHMARK(BM_FrontEnds)
    ->ArgsProduct({{0, 1, 2}, {0, 1}})
    ->ArgNames({"front_end", "shape"})
    ->Unit(benchmark::kMicrosecond);

// The defaults' member network as a deep ensemble of E MC-dropout members (E x 10 passes),
// Vulpi's shape, one window: on the fast path (one network per member) and through the
// LibTorch modules. mixed:1 is the ensemble of mixed front ends of the defaults study (3 raw
// members and one raw+spectrogram, frames of 32 samples every 8: 0.64 s / 0.16 s at 50 Hz).
// int16:1 runs the members' convolutions in 16-bit integers.
void BM_Ensembles(benchmark::State& state) {
  const int members = static_cast<int>(state.range(0));
  const bool fast = state.range(1) == 1;
  const bool mixed = state.range(2) == 1;
  const bool int16 = state.range(3) == 1;
  constexpr int kChannels = 10, kWindow = 100;
  classifier::ModelSpec spec;  // the defaults' members; E = 3 is the defaults
  spec.mc_samples = kPasses;
  spec.uq_method = members > 1 ? "ensemble" : "mc-dropout";
  spec.member_uq = "mc-dropout";
  spec.ensemble_members = members;
  if (mixed) spec.member_front_ends = {"raw", "raw", "raw", "raw+spectrogram"};
  auto model = *classifier::TerrainClassifier::create(spec, kChannels, kWindow, kClasses, 1);
  model.setFastInference(fast);
  if (int16 && !model.setInferencePrecision("int16").ok()) {
    state.SkipWithError("int16 refused");
    return;
  }
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0, 1);
  std::vector<float> x(static_cast<std::size_t>(kChannels) * kWindow);
  for (auto& v : x) v = n(rng);
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(x.data(), 1, kPasses));
  state.SetLabel(absl::StrCat(spec.ensemble_members, " x ", kPasses, " passes, ",
                              mixed ? "mixed front ends, " : "",
                              fast ? "fast path " + model.inferencePrecision() : "LibTorch"));
}
BENCHMARK(BM_Ensembles)
    ->ArgsProduct({{1, 3, 5}, {1, 0}, {0}, {0}})
    ->Args({3, 1, 0, 1})
    ->Args({4, 1, 1, 0})
    ->Args({4, 0, 1, 0})
    ->ArgNames({"members", "fast", "mixed", "int16"})
    ->Unit(benchmark::kMicrosecond);

}  // namespace
}  // namespace regolith

BENCHMARK_MAIN();
