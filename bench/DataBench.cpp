// Data ingestion figures: CSV parsing rows/s and resampling + windowing channel-samples/s.
// Run: build/bench/bench_data
#include <benchmark/benchmark.h>

#include <filesystem>
#include <fstream>
#include <random>

#include "regolith/classifier/CsvTable.h"
#include "regolith/classifier/DatasetLoader.h"
#include "regolith/classifier/Windowing.h"

namespace {
using namespace regolith::classifier;

// A Vulpi-like IMU file: time in seconds and 6 float channels, `rows` rows.
std::string writeImuCsv(int rows) {
  const auto path = (std::filesystem::temp_directory_path() / ("regolith_bench_" + std::to_string(rows) + ".csv")).string();
  if (std::filesystem::exists(path)) return path;
  std::ofstream out(path);
  out << "time,wx,wy,wz,ax,ay,az\n";
  std::mt19937 rng(1);
  std::normal_distribution<float> n(0, 1);
  for (int i = 0; i < rows; ++i) {
    out << i * 0.02 << ',' << n(rng) << ',' << n(rng) << ',' << n(rng) << ',' << n(rng) << ',' << n(rng) << ','
        << 9.81f + n(rng) << '\n';
  }
  return path;
}

void BM_ReadCsv(benchmark::State& state) {
  const int rows = static_cast<int>(state.range(0));
  const auto path = writeImuCsv(rows);
  CsvColumns cols{"time", "s", {"wx", "wy", "wz", "ax", "ay", "az"}, ""};
  for (auto _ : state) benchmark::DoNotOptimize(readCsvTable(path, cols));
  state.counters["rows_per_s"] = benchmark::Counter(static_cast<double>(rows) * state.iterations(), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ReadCsv)->Arg(200000)->Unit(benchmark::kMillisecond);

// 10 channels at ~50 Hz with 1-ms timestamp jitter.
std::pair<std::vector<Timestamp>, ChannelMatrix> jitteryStream(Eigen::Index n) {
  std::vector<Timestamp> t(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i) t[static_cast<std::size_t>(i)] = i * 20'000'000LL + (i % 3) * 1'000'000LL;
  return {std::move(t), ChannelMatrix::Random(10, n)};
}

// The stream onto a 100 Hz clock, then 400/100 windows gathered.
void BM_ResampleAndWindow(benchmark::State& state) {
  const Eigen::Index n = state.range(0);
  const auto [t, v] = jitteryStream(n);
  std::int64_t produced = 0;
  for (auto _ : state) {
    Recording rec;
    rec.values = resample(t, v, t.front(), t.back(), 100, ResampleMode::kLinear, &rec.time_ns);
    rec.labels.assign(rec.time_ns.size(), 0);
    const WindowSpec spec{400, 100};
    const auto windows = slidingWindows(rec, 0, spec, 0, rec.sampleCount());
    std::vector<Eigen::Index> rows(10);
    for (int c = 0; c < 10; ++c) rows[c] = c;
    const auto batch = gatherWindows({rec}, windows, rows, spec);
    benchmark::DoNotOptimize(batch.data.data());
    produced += rec.values.size();  // channel-samples of the aligned log, each resampled and windowed
  }
  state.counters["channel_samples_per_s"] = benchmark::Counter(static_cast<double>(produced), benchmark::Counter::kIsRate);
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
  state.counters["channel_samples_per_s"] = benchmark::Counter(static_cast<double>(produced), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_ResampleOnly)->Arg(500000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
