// Data ingestion figures: CSV parsing rows/s and resampling + windowing channel-samples/s;
// the novelty model's cost per window (signature, terrain density, waveform model).
// Run: build/bench/bench_data
#include <benchmark/benchmark.h>

#include <filesystem>
#include <fstream>
#include <random>

#include "regolith/classifier/DatasetLoader.h"
#include "regolith/classifier/Novelty.h"
#include "regolith/classifier/Windowing.h"
#include "regolith/telemetry/CsvTable.h"

namespace {
using namespace regolith::classifier;
namespace telemetry = regolith::telemetry;

// A Vulpi-like IMU file: time in seconds and 6 float channels, `rows` rows.
std::string writeImuCsv(int rows) {
  const auto path =
      (std::filesystem::temp_directory_path() / ("regolith_bench_" + std::to_string(rows) + ".csv"))
          .string();
  if (std::filesystem::exists(path)) return path;
  std::ofstream out(path);
  out << "time,wx,wy,wz,ax,ay,az\n";
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0, 1);
  for (int i = 0; i < rows; ++i) {
    out << i * 0.02 << ',' << n(rng) << ',' << n(rng) << ',' << n(rng) << ',' << n(rng) << ','
        << n(rng) << ',' << 9.81f + n(rng) << '\n';
  }
  return path;
}

void BM_ReadCsv(benchmark::State& state) {
  const int rows = static_cast<int>(state.range(0));
  const auto path = writeImuCsv(rows);
  telemetry::CsvColumns cols{"time", "s", {"wx", "wy", "wz", "ax", "ay", "az"}, ""};
  for (auto _ : state) benchmark::DoNotOptimize(telemetry::readCsvTable(path, cols));
  state.counters["rows_per_s"] = benchmark::Counter(static_cast<double>(rows) * state.iterations(),
                                                    benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ReadCsv)->Arg(200000)->Unit(benchmark::kMillisecond);

// 10 channels at ~50 Hz with 1-ms timestamp jitter.
std::pair<std::vector<telemetry::Timestamp>, telemetry::ChannelMatrix> jitteryStream(
    Eigen::Index n) {
  std::vector<telemetry::Timestamp> t(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i)
    t[static_cast<std::size_t>(i)] = i * 20'000'000LL + (i % 3) * 1'000'000LL;
  return {std::move(t), telemetry::ChannelMatrix::Random(10, n)};
}

// The stream onto a 100 Hz clock, then 400/100 windows gathered.
void BM_ResampleAndWindow(benchmark::State& state) {
  const Eigen::Index n = state.range(0);
  const auto [t, v] = jitteryStream(n);
  std::int64_t produced = 0;
  for (auto _ : state) {
    telemetry::Recording rec;
    rec.values = resample(t, v, t.front(), t.back(), 100, ResampleMode::kLinear, &rec.time_ns);
    rec.labels.assign(rec.time_ns.size(), 0);
    const telemetry::WindowSpec spec{400, 100};
    const auto windows = slidingWindows(rec, 0, spec, 0, rec.sampleCount());
    std::vector<Eigen::Index> rows(10);
    for (int c = 0; c < 10; ++c) rows[c] = c;
    const auto batch = gatherWindows({rec}, windows, rows, spec);
    benchmark::DoNotOptimize(batch.data.data());
    produced +=
        rec.values.size();  // channel-samples of the aligned log, each resampled and windowed
  }
  state.counters["channel_samples_per_s"] =
      benchmark::Counter(static_cast<double>(produced), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ResampleAndWindow)->Arg(500000)->Unit(benchmark::kMillisecond);

void BM_ResampleOnly(benchmark::State& state) {
  const Eigen::Index n = state.range(0);
  const auto [t, v] = jitteryStream(n);
  std::int64_t produced = 0;
  for (auto _ : state) {
    const auto out = resample(t, v, t.front(), t.back(), 100, ResampleMode::kLinear);
    benchmark::DoNotOptimize(out.data());
    produced += out.size();
  }
  state.counters["channel_samples_per_s"] =
      benchmark::Counter(static_cast<double>(produced), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ResampleOnly)->Arg(500000)->Unit(benchmark::kMillisecond);

// Scoring one window for novelty: channels x samples from the arguments (18 x 400 is the
// demo model at 200 Hz, 2 s; 10 x 100 Vulpi at 50 Hz), 5 classes.
void BM_NoveltyScore(benchmark::State& state) {
  const int channels = static_cast<int>(state.range(0)), samples = static_cast<int>(state.range(1));
  std::mt19937 rng(3);
  std::normal_distribution<float> n(0, 1);
  const auto batch = [&](int count) {
    WindowBatch b;
    b.count = count, b.channels = channels, b.window = samples;
    for (int i = 0; i < count; ++i) {
      b.labels.push_back(i % 5);
      for (int k = 0; k < channels * samples; ++k) b.data.push_back(n(rng) * (1 + i % 5));
    }
    return b;
  };
  const auto train = batch(500), validation = batch(200);
  auto model = NoveltyModel::fit(train, validation, std::vector<double>(200, 0.1), 5);
  if (!model.ok()) state.SkipWithError(std::string(model.status().message()).c_str());
  Prediction p;
  p.predictive_entropy = Eigen::VectorXf::Constant(64, 0.1f);
  const auto windows = batch(64);
  for (auto _ : state) {
    benchmark::DoNotOptimize(model->score(p, windows.data.data(), 64));
  }
  state.SetItemsProcessed(state.iterations() * 64);
  state.counters["us_per_window"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * 64,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
}
BENCHMARK(BM_NoveltyScore)->Args({18, 400})->Args({10, 100})->Unit(benchmark::kMillisecond);

// The waveform model's share of that cost (WaveformModel::score), the same shapes.
void BM_WaveformScore(benchmark::State& state) {
  const int channels = static_cast<int>(state.range(0)), samples = static_cast<int>(state.range(1));
  std::mt19937 rng(4);
  std::normal_distribution<float> n(0, 1);
  WindowBatch train;
  train.count = 500, train.channels = channels, train.window = samples;
  for (int k = 0; k < 500 * channels * samples; ++k) train.data.push_back(n(rng));
  train.labels.assign(500, 0);
  auto model = WaveformModel::fit(train);
  if (!model.ok()) state.SkipWithError(std::string(model.status().message()).c_str());
  for (auto _ : state) benchmark::DoNotOptimize(model->score(train.data.data(), 64));
  state.SetItemsProcessed(state.iterations() * 64);
  state.counters["us_per_window"] =
      benchmark::Counter(static_cast<double>(state.iterations()) * 64,
                         benchmark::Counter::kIsRate | benchmark::Counter::kInvert);
  state.counters["patch"] = model->patch();
}
BENCHMARK(BM_WaveformScore)->Args({18, 400})->Args({10, 100})->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
