#pragma once
// Cost fields shared by the benchmarks.

#include <memory>
#include <random>

#include "regolith/mapping/TerrainMap.h"

namespace regolith::bench {

// An n x n snapshot at 0.5 m: firm ground, costly soft patches, uncertain patches and lethal
// blocks, placed with a fixed seed.
inline std::shared_ptr<const mapping::MapSnapshot> obstacleField(int n) {
  mapping::GridGeometry g;
  g.resolution_m = 0.5;
  g.rows = g.columns = n;
  auto cells = std::make_shared<mapping::CellStore>(3, 1.0f);
  using mapping::CellStore;
  const auto set = [&](int r, int c, float a0, float a1, float a2) {
    float* cell = cells->mutableCell({r, c});
    cell[CellStore::kCount * CellStore::kStride] = cell[CellStore::kWeight * CellStore::kStride] =
        1;
    cell[(CellStore::kAlpha + 0) * CellStore::kStride] = a0;
    cell[(CellStore::kAlpha + 1) * CellStore::kStride] = a1;
    cell[(CellStore::kAlpha + 2) * CellStore::kStride] = a2;
  };
  for (int r = 0; r < n; ++r) {
    for (int c = 0; c < n; ++c) set(r, c, 50.f, 0.5f, 0.5f);
  }
  std::mt19937 rng(3);
  std::uniform_int_distribution<int> pos(0, n - 1), size(n / 40, n / 10);
  const auto paint = [&](int k, float a0, float a1, float a2) {
    for (int i = 0; i < k; ++i) {
      const int r0 = pos(rng), c0 = pos(rng), h = size(rng), w = size(rng);
      for (int r = r0; r < std::min(n, r0 + h); ++r) {
        for (int c = c0; c < std::min(n, c0 + w); ++c) {
          set(r, c, a0, a1, a2);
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
      mapping::ClassCatalogue({{"firm", 0.2}, {"soft", 2.0}, {"cliff", 0.0, true}}), 1,
      std::move(cells));
}

}  // namespace regolith::bench
