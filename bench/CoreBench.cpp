// Core figures: MC inference of the demo model, map fusion, grid-optimal planning.
// Run: build/bench/bench_core
#include <benchmark/benchmark.h>

#include <filesystem>
#include <random>

#include "Fields.h"
#include "regolith/classifier/TerrainClassifier.h"
#include "regolith/mapping/MapStore.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/planner/RoutePlanner.h"

namespace {
using namespace regolith;

// The demo's CNN (18 channels, window 400, filters 16/32, kernels 8/5, pool 4), M = 10 passes;
// int16:1 runs its convolutions in 16-bit integers (inference_precision "int16").
void BM_McInferenceDemoCnn(benchmark::State& state) {
  classifier::ModelSpec spec;
  spec.uq_method = "mc-dropout";  // the demo's one network, not the defaults' ensemble
  spec.filters = {16, 32};
  spec.kernels = {8, 5};
  spec.pool = 4;
  auto model = *classifier::TerrainClassifier::create(spec, 18, 400, 2, 1);
  if (state.range(1) == 1 && !model.setInferencePrecision("int16").ok()) {
    state.SkipWithError("int16 refused");
    return;
  }
  const int windows = static_cast<int>(state.range(0));
  std::vector<float> x(static_cast<std::size_t>(windows) * 18 * 400, 0.1f);
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(x.data(), windows, 10));
  state.SetItemsProcessed(state.iterations() * windows);
  state.SetLabel("windows/s in items_per_second, " + model.inferencePrecision());
}
BENCHMARK(BM_McInferenceDemoCnn)
    ->ArgsProduct({{1, 32}, {0, 1}})
    ->ArgNames({"windows", "int16"})
    ->Unit(benchmark::kMillisecond);

void BM_FuseWindow(benchmark::State& state) {
  mapping::GridGeometry g;
  g.origin_m = {-500, -500};
  g.resolution_m = 0.25;
  g.rows = g.columns = 4000;
  mapping::TerrainMap map(g, *mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                          mapping::ClassCatalogue::rockAndSand());
  mapping::TerrainObservation obs;
  for (int i = 0; i < 400; ++i) obs.track_m.emplace_back(i * 0.005, 0.0, 0.0);  // 2 m at 0.5 m/s
  obs.track_m = mapping::thinTrack(obs.track_m, g.resolution_m / 4);  // as DurableMap fuses it
  obs.probabilities = {0.3f, 0.7f};
  obs.predictive_entropy = 0.6f;
  std::int64_t cells = 0;
  for (auto _ : state) cells += map.fuse(obs)->cells_updated;
  state.counters["cell_updates_per_s"] =
      benchmark::Counter(static_cast<double>(cells), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_FuseWindow)->Unit(benchmark::kMicrosecond);

// Durable append of one window's observation (WAL, synchronous FULL: one fsync per estimate),
// and replay of a stored map at start-up.
mapping::TerrainObservation sampleObservation(int i) {
  mapping::TerrainObservation obs;
  for (int k = 0; k < 20; ++k)
    obs.track_m.emplace_back((i % 400) * 0.5 + k * 0.1, (i / 400) * 2.0, 0.0);
  obs.probabilities = {0.3f, 0.7f};
  obs.predictive_entropy = 0.6f;
  return obs;
}

void BM_StoreAppend(benchmark::State& state) {
  const auto path = std::filesystem::temp_directory_path() / "regolith_bench_store.sqlite";
  std::filesystem::remove(path);
  auto store = *mapping::MapStore::open(path.string());
  int i = 0;
  for (auto _ : state) benchmark::DoNotOptimize(store->append("bench", sampleObservation(i++)));
  state.SetItemsProcessed(state.iterations());
}
BENCHMARK(BM_StoreAppend)->Unit(benchmark::kMicrosecond);

void BM_StoreReplay(benchmark::State& state) {
  const auto path = std::filesystem::temp_directory_path() / "regolith_bench_replay.sqlite";
  std::filesystem::remove(path);
  const int n = static_cast<int>(state.range(0));
  {
    auto store = *mapping::MapStore::open(path.string());
    for (int i = 0; i < n; ++i) (void)store->append("bench", sampleObservation(i));
  }
  mapping::GridGeometry g;
  g.resolution_m = 0.25;
  g.rows = g.columns = 2000;
  for (auto _ : state) {
    mapping::TerrainMap map(g, *mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                            mapping::ClassCatalogue::rockAndSand());
    auto store = *mapping::MapStore::open(path.string());
    benchmark::DoNotOptimize(store->replay(map));
  }
  state.SetItemsProcessed(state.iterations() * n);
}
BENCHMARK(BM_StoreReplay)->Arg(3600)->Unit(benchmark::kMillisecond);

void BM_GridOptimal(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  auto field = *planner::CostField::build(bench::obstacleField(n), {1.0});
  // Corner to corner, nudged off any obstacle.
  planner::Position start(2, 2), goal(n * 0.5 - 2, n * 0.5 - 2);
  for (auto _ : state) {
    auto route = planner::gridOptimalRoute(field, start, goal);
    if (!route.ok()) state.SkipWithError(std::string(route.status().message()).c_str());
    benchmark::DoNotOptimize(route);
  }
}
BENCHMARK(BM_GridOptimal)->Arg(200)->Arg(500)->Arg(1000)->Unit(benchmark::kMillisecond);

}  // namespace

BENCHMARK_MAIN();
