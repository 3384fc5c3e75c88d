// The map at site scale: snapshot and export of a fully observed 4096 x 4096 region, and the
// memory of a 10 km x 10 km site at 0.25 m after 50 km of traverses.
// Run: build/bench/bench_map; figures in the README.
#include <benchmark/benchmark.h>

#include <cmath>
#include <filesystem>
#include <random>

#include "regolith/mapping/Export.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/planner/CostField.h"

namespace regolith {
namespace {

constexpr int kSide = 4096;

// A 4096^2-cell map at 0.25 m with every cell observed (random class evidence).
mapping::TerrainMap& observedMap() {
  static mapping::TerrainMap* map = [] {
    mapping::GridGeometry g;
    g.origin_m = {-512, -512};
    g.resolution_m = 0.25;
    g.rows = g.columns = kSide;
    mapping::CellStore cells(2, 0.25f);
    std::mt19937 rng(1);
    std::uniform_real_distribution<float> u(0, 5);
    for (int r = 0; r < kSide; ++r) {
      for (int c = 0; c < kSide; ++c) {
        float* cell = cells.mutableCell({r, c});
        const auto at = [&](int p) -> float& { return cell[p * mapping::CellStore::kStride]; };
        at(mapping::CellStore::kCount) = 1 + (r + c) % 5;
        at(mapping::CellStore::kWeight) = 1;
        at(mapping::CellStore::kAlpha) = 0.25f + u(rng);
        at(mapping::CellStore::kAlpha + 1) = 0.25f + u(rng);
      }
    }
    return new mapping::TerrainMap(g,
                                   *mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                                   mapping::ClassCatalogue::rockAndSand(), {}, std::move(cells));
  }();
  return *map;
}

mapping::TerrainObservation window(double x, double y) {
  mapping::TerrainObservation obs;
  for (int i = 0; i < 20; ++i) obs.track_m.emplace_back(x + i * 0.1, y, 0.0);
  obs.probabilities = {0.4f, 0.6f};
  obs.predictive_entropy = 0.5f;
  return obs;
}

// A reader's snapshot while a stream keeps fusing: each iteration fuses one window (which
// copies the tiles it touches that the previous snapshot still shares) and takes a snapshot.
void BM_Snapshot4096(benchmark::State& state) {
  auto& map = observedMap();
  int i = 0;
  for (auto _ : state) {
    state.PauseTiming();
    (void)map.fuse(window(-500 + (i++ % 900), 10));
    state.ResumeTiming();
    benchmark::DoNotOptimize(map.snapshot());
  }
  state.counters["tiles"] = static_cast<double>(map.snapshot()->cells().tileCount());
  state.counters["MB"] = static_cast<double>(map.storageBytes()) / 1e6;
}
BENCHMARK(BM_Snapshot4096)->Unit(benchmark::kMillisecond);

void BM_CostLayer4096(benchmark::State& state) {
  const auto s = observedMap().snapshot();
  const auto range = *mapping::cellsIn(s->geometry(), s->geometry().extent());
  for (auto _ : state) benchmark::DoNotOptimize(s->layer({mapping::LayerKind::kCost}, range));
  state.counters["Mcells/s"] =
      benchmark::Counter(kSide * kSide * 1e-6, benchmark::Counter::kIsIterationInvariantRate);
}
BENCHMARK(BM_CostLayer4096)->Unit(benchmark::kMillisecond);

// The planner's cost field over the whole 4096^2 map (built for every PlanPath); arg: CVaR
// alpha x 10 (0 = expected cost).
void BM_CostField4096(benchmark::State& state) {
  const auto s = observedMap().snapshot();
  planner::CostOptions options;
  options.risk_weight = 1.0;
  options.cvar_alpha = static_cast<double>(state.range(0)) / 10;
  for (auto _ : state) benchmark::DoNotOptimize(planner::CostField::build(s, options));
}
BENCHMARK(BM_CostField4096)->Arg(0)->Arg(2)->Unit(benchmark::kMillisecond);

// Arg 0: the planning bands (cost, entropy, epistemic, observation count); arg 1: every band.
std::vector<mapping::LayerRequest> exportBands(std::int64_t which) {
  if (which != 0) return {};  // every layer
  return {{mapping::LayerKind::kCost},
          {mapping::LayerKind::kEntropy},
          {mapping::LayerKind::kEpistemic},
          {mapping::LayerKind::kObservationCount}};
}

// The layer extraction part of an export alone.
void BM_RasterFromSnapshot4096(benchmark::State& state) {
  const auto s = observedMap().snapshot();
  const auto layers = exportBands(state.range(0));
  for (auto _ : state) {
    benchmark::DoNotOptimize(mapping::rasterFromSnapshot(*s, s->geometry().extent(), layers));
  }
}
BENCHMARK(BM_RasterFromSnapshot4096)->Arg(0)->Arg(1)->Unit(benchmark::kMillisecond);

// Arg 1: 0 DEFLATE (the default), 1 ZSTD, 2 no compression.
void BM_ExportGeoTiff4096(benchmark::State& state) {
  const auto s = observedMap().snapshot();
  const auto layers = exportBands(state.range(0));
  mapping::GeoTiffOptions options;
  options.compression = state.range(1) == 0   ? mapping::TiffCompression::kDeflate
                        : state.range(1) == 1 ? mapping::TiffCompression::kZstd
                                              : mapping::TiffCompression::kNone;
  const auto path = (std::filesystem::temp_directory_path() / "regolith_bench_export.tif").string();
  for (auto _ : state) {
    benchmark::DoNotOptimize(
        mapping::writeGeoTiff(path, *s, s->geometry().extent(), layers, options));
  }
  state.SetLabel(mapping::tiffCompressionName(options.compression));
  state.counters["bands"] =
      static_cast<double>(layers.empty() ? mapping::allLayers(2).size() : layers.size());
  state.counters["file_MB"] = static_cast<double>(std::filesystem::file_size(path)) / 1e6;
  std::filesystem::remove(path);
}
BENCHMARK(BM_ExportGeoTiff4096)
    ->ArgsProduct({{0, 1}, {0, 1, 2}})
    ->ArgNames({"all_bands", "codec"})
    ->Unit(benchmark::kMillisecond)
    ->Iterations(2);

// 10 km x 10 km at 0.25 m; 50 km of traverses as 2-m windows along a random walk of 500-m legs.
void BM_SiteMemory50km(benchmark::State& state) {
  for (auto _ : state) {
    mapping::GridGeometry g;
    g.origin_m = {-5000, -5000};
    g.resolution_m = 0.25;
    g.rows = g.columns = 40000;
    mapping::TerrainMap map(g, *mapping::GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                            mapping::ClassCatalogue::rockAndSand());
    std::mt19937 rng(5);
    std::uniform_real_distribution<double> heading(0, 2 * M_PI);
    double x = 0, y = 0, driven = 0;
    while (driven < 50000) {
      const double h = heading(rng);
      for (int s = 0; s < 250; ++s) {  // a 500-m leg
        const double nx = std::clamp(x + 2 * std::cos(h), -4990.0, 4990.0);
        const double ny = std::clamp(y + 2 * std::sin(h), -4990.0, 4990.0);
        mapping::TerrainObservation obs;
        obs.track_m = {{x, y, 0}, {nx, ny, 0}};
        obs.probabilities = {0.4f, 0.6f};
        (void)map.fuse(obs);
        x = nx, y = ny, driven += 2;
      }
    }
    state.counters["MB"] = static_cast<double>(map.storageBytes()) / 1e6;
    state.counters["tiles"] = static_cast<double>(map.snapshot()->cells().tileCount());
    state.counters["observed_Mcells"] = static_cast<double>(map.snapshot()->observedCells()) / 1e6;
  }
}
BENCHMARK(BM_SiteMemory50km)->Unit(benchmark::kMillisecond)->Iterations(1);

}  // namespace
}  // namespace regolith

BENCHMARK_MAIN();
