// Core figures: MC inference of the demo model, map fusion, grid-optimal planning.
// Run: build/bench/bench_core
#include <benchmark/benchmark.h>

#include <random>

#include "regolith/classifier/TerrainClassifier.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/planner/RoutePlanner.h"

namespace {
using namespace regolith;

// The demo's CNN (18 channels, window 400, filters 16/32, kernels 8/5, pool 4), M = 10 passes.
void BM_McInferenceDemoCnn(benchmark::State& state) {
  classifier::ModelSpec spec;
  spec.filters = {16, 32};
  spec.kernels = {8, 5};
  spec.pool = 4;
  auto model = *classifier::TerrainClassifier::create(spec, 18, 400, 2, 1);
  const int windows = static_cast<int>(state.range(0));
  std::vector<float> x(static_cast<std::size_t>(windows) * 18 * 400, 0.1f);
  for (auto _ : state) benchmark::DoNotOptimize(model.predict(x.data(), windows, 10));
  state.SetItemsProcessed(state.iterations() * windows);
  state.SetLabel("windows/s in items_per_second");
}
BENCHMARK(BM_McInferenceDemoCnn)->Arg(1)->Arg(32)->Unit(benchmark::kMillisecond);

void BM_FuseWindow(benchmark::State& state) {
  mapping::GridGeometry g;
  g.origin_m = {-500, -500};
  g.resolution_m = 0.25;
  g.rows = g.columns = 4000;
  mapping::TerrainMap map(g, *mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                          mapping::ClassCatalogue::rockAndSand());
  mapping::TerrainObservation obs;
  for (int i = 0; i < 400; ++i) obs.track_m.emplace_back(i * 0.005, 0.0, 0.0);  // 2 m at 0.5 m/s
  obs.probabilities = {0.3f, 0.7f};
  obs.predictive_entropy = 0.6f;
  std::int64_t cells = 0;
  for (auto _ : state) cells += map.fuse(obs)->cells_updated;
  state.counters["cell_updates_per_s"] =
      benchmark::Counter(static_cast<double>(cells), benchmark::Counter::kIsRate);
}
BENCHMARK(BM_FuseWindow)->Unit(benchmark::kMicrosecond);

// An n x n snapshot at 0.5 m: firm ground, costly soft patches, uncertain patches and lethal
// blocks, placed with a fixed seed.
std::shared_ptr<const mapping::MapSnapshot> obstacleField(int n) {
  mapping::GridGeometry g;
  g.resolution_m = 0.5;
  g.rows = g.columns = n;
  auto cells = std::make_shared<mapping::MapSnapshot::Cells>();
  cells->alpha = {mapping::Layer::Constant(n, n, 50.f), mapping::Layer::Constant(n, n, 0.5f),
                  mapping::Layer::Constant(n, n, 0.5f)};
  cells->count = cells->weight = mapping::Layer::Ones(n, n);
  cells->elevation_sum = cells->classifier_entropy_sum = cells->mutual_information_sum = mapping::Layer::Zero(n, n);
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> pos(0, n - 1), size(n / 40, n / 10);
  const auto paint = [&](int k, float a0, float a1, float a2) {
    for (int i = 0; i < k; ++i) {
      const int r0 = pos(rng), c0 = pos(rng), h = size(rng), w = size(rng);
      for (int r = r0; r < std::min(n, r0 + h); ++r) {
        for (int c = c0; c < std::min(n, c0 + w); ++c) {
          cells->alpha[0](r, c) = a0, cells->alpha[1](r, c) = a1, cells->alpha[2](r, c) = a2;
        }
      }
    }
  };
  paint(30, 0.5f, 50.f, 0.5f);  // soft ground
  paint(30, 5.f, 5.f, 0.5f);    // uncertain between firm and soft
  paint(20, 0.5f, 0.5f, 50.f);  // lethal
  auto frame = mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0);
  return std::make_shared<mapping::MapSnapshot>(
      g, std::make_shared<const mapping::GeoFrame>(*frame),
      mapping::ClassCatalogue({{"firm", 0.2}, {"soft", 2.0}, {"cliff", 0.0, true}}), 1, std::move(cells));
}

void BM_GridOptimal(benchmark::State& state) {
  const int n = static_cast<int>(state.range(0));
  auto field = *planner::CostField::build(obstacleField(n), {1.0});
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
