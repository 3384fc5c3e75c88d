// Derived layers over a cell range: the extraction behind GetMap, exports and the octree.
// Each tile block is read once for all requested bands, in the tile's own (row-major) order,
// and large ranges are split into tile-aligned column stripes extracted in parallel.
#include <algorithm>
#include <array>
#include <cmath>
#include <limits>
#include <thread>

#include "regolith/mapping/TerrainMap.h"

namespace regolith::mapping {
namespace {

constexpr int kT = CellStore::kTileSize;
constexpr int kS = CellStore::kStride;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();
// Below this many cells a range is extracted on the calling thread (GetMap tiles, small
// regions); above it, thread start-up is noise next to the work.
constexpr std::int64_t kParallelCells = 1 << 20;
// Extraction is memory-bound well before this many threads.
constexpr unsigned kMaxThreads = 8;

// The cells of one tile inside the range: map rows [r0, r1), columns [c0, c1).
struct Block {
  const float* tile;  // null for a tile never written
  int tr0, tc0, r0, r1, c0, c1;
  int width() const { return c1 - c0; }
  int cells() const { return (r1 - r0) * width(); }
  // Calls f(i, cell) for every cell in block order (i = row offset * width + column offset);
  // plane p of the cell is cell[p * kS].
  template <class F>
  void forEachCell(F&& f) const {
    int i = 0;
    for (int r = r0; r < r1; ++r) {
      const float* row = tile + (r - tr0) * kT + (c0 - tc0);
      for (int c = 0; c < width(); ++c) f(i++, row + c);
    }
  }
};

// Where one band's values go: a column-major Layer (row 0 south) or GDAL-ordered lines.
struct Output {
  float* data;
  bool north_up;  // rows north first, each west to east
};

struct Extraction {
  const std::vector<LayerRequest>& requests;
  const CellRange& range;
  std::vector<Output> out;
  int classes;
  std::vector<float> costs;
  float prior_alpha;
  bool mask_unobserved = true;
  // With mask_unobserved off: the planes of a never-written tile (the uniform prior), so its
  // cells are computed like any other.
  std::vector<float> default_tile;

  // The value for cells never observed: count 0, epistemic share 1, otherwise no data.
  static float unobserved(LayerKind kind) {
    return kind == LayerKind::kObservationCount ? 0.f : kind == LayerKind::kEpistemic ? 1.f : kNaN;
  }

  void block(Block b) const {
    std::array<float, kS> sum, value;
    std::array<bool, kS> observed;
    const int K = classes;
    if (!b.tile && !mask_unobserved) b.tile = default_tile.data();
    if (b.tile) {
      b.forEachCell([&](int i, const float* cell) {
        observed[i] = cell[CellStore::kCount * kS] > 0;
        const float* alpha = cell + CellStore::kAlpha * kS;
        float s = 0;
        for (int k = 0; k < K; ++k) s += alpha[k * kS];
        sum[i] = s;
      });
    }
    for (std::size_t band = 0; band < requests.size(); ++band) {
      const LayerRequest& request = requests[band];
      if (b.tile) compute(request, b, sum.data(), value.data());
      const float missing = unobserved(request.kind);
      const int w = b.width();
      const auto at = [&](int i) {
        return b.tile && (observed[i] || !mask_unobserved) ? value[i] : missing;
      };
      if (out[band].north_up) {  // one contiguous run per block row
        for (int r = 0; r < b.r1 - b.r0; ++r) {
          float* line = out[band].data +
                        static_cast<std::ptrdiff_t>(range.rows - 1 - (b.r0 + r - range.row0)) *
                            range.columns +
                        (b.c0 - range.column0);
          for (int c = 0; c < w; ++c) line[c] = at(r * w + c);
        }
      } else {  // column-major: one contiguous run per block column
        for (int c = 0; c < w; ++c) {
          float* column = out[band].data +
                          static_cast<std::ptrdiff_t>(b.c0 + c - range.column0) * range.rows +
                          (b.r0 - range.row0);
          for (int r = 0; r < b.r1 - b.r0; ++r) column[r] = at(r * w + c);
        }
      }
    }
  }

  // One band's values for every cell of a written tile block (masked by the caller).
  void compute(const LayerRequest& request, const Block& b, const float* sum, float* v) const {
    const int K = classes;
    const auto plane = [](const float* cell, int p) { return cell[p * kS]; };
    const auto alpha = [](const float* cell, int k) { return cell[(CellStore::kAlpha + k) * kS]; };
    switch (request.kind) {
      case LayerKind::kObservationCount:
        b.forEachCell([&](int i, const float* c) { v[i] = plane(c, CellStore::kCount); });
        return;
      case LayerKind::kCost:
        b.forEachCell([&](int i, const float* c) {
          float weighted = 0;
          for (int k = 0; k < K; ++k) weighted += alpha(c, k) * costs[k];
          v[i] = weighted / sum[i];
        });
        return;
      case LayerKind::kRiskCost:
        b.forEachCell([&](int i, const float* c) {
          float m = 0, m2 = 0;
          for (int k = 0; k < K; ++k) {
            const float p = alpha(c, k) / sum[i];
            m += p * costs[k], m2 += p * costs[k] * costs[k];
          }
          v[i] = m + std::sqrt(std::max(0.f, m2 - m * m));
        });
        return;
      case LayerKind::kEntropy:
        b.forEachCell([&](int i, const float* c) {
          float h = 0;
          for (int k = 0; k < K; ++k) {
            const float p = alpha(c, k) / sum[i];
            if (p > 0) h -= p * std::log(p);
          }
          v[i] = h;
        });
        return;
      case LayerKind::kClassProbability:
        b.forEachCell(
            [&](int i, const float* c) { v[i] = alpha(c, request.class_index) / sum[i]; });
        return;
      case LayerKind::kArgmaxClass:
        b.forEachCell([&](int i, const float* c) {
          int best = 0;
          for (int k = 1; k < K; ++k) {
            if (alpha(c, k) > alpha(c, best)) best = k;
          }
          v[i] = static_cast<float>(best);
        });
        return;
      case LayerKind::kEpistemic:
        b.forEachCell(
            [&](int i, const float*) { v[i] = static_cast<float>(K) * prior_alpha / sum[i]; });
        return;
      case LayerKind::kElevation:
        b.forEachCell([&](int i, const float* c) {
          v[i] = plane(c, CellStore::kElevationSum) / plane(c, CellStore::kWeight);
        });
        return;
      case LayerKind::kClassifierEntropy:
        b.forEachCell([&](int i, const float* c) {
          v[i] = plane(c, CellStore::kEntropySum) / plane(c, CellStore::kCount);
        });
        return;
      case LayerKind::kMutualInformation:
        b.forEachCell([&](int i, const float* c) {
          v[i] = plane(c, CellStore::kMutualInfoSum) / plane(c, CellStore::kCount);
        });
        return;
      case LayerKind::kLastUpdate:
        b.forEachCell([&](int i, const float* c) { v[i] = plane(c, CellStore::kLastUpdate); });
        return;
    }
    std::fill(v, v + b.cells(), kNaN);
  }
};

}  // namespace

void MapSnapshot::extract(const std::vector<LayerRequest>& requests, const CellRange& range,
                          const std::vector<float*>& out, bool north_up,
                          Unobserved unobserved) const {
  Extraction extraction{requests, range, {}, classes(), {}, priorAlpha(), true, {}};
  for (float* data : out) extraction.out.push_back({data, north_up});
  if (unobserved == Unobserved::kEvidence) {
    extraction.mask_unobserved = false;
    extraction.default_tile.resize(static_cast<std::size_t>(cells_->planes()) * kS);
    for (int p = 0; p < cells_->planes(); ++p) {
      std::fill_n(extraction.default_tile.begin() + static_cast<std::ptrdiff_t>(p) * kS, kS,
                  cells_->defaultValue(p));
    }
  }
  for (const auto& c : catalogue_.classes()) extraction.costs.push_back(static_cast<float>(c.cost));
  const auto run = [&](const CellRange& part) {
    cells_->forEachBlock(part,
                         [&](const float* tile, int tr0, int tc0, int r0, int r1, int c0, int c1) {
                           extraction.block({tile, tr0, tc0, r0, r1, c0, c1});
                         });
  };
  // Stripes of whole tile columns: each thread writes its own cells of every output.
  const int first_tile = range.column0 / kT;
  const int tile_columns =
      range.columns > 0 ? (range.column0 + range.columns - 1) / kT - first_tile + 1 : 0;
  const std::int64_t cells = static_cast<std::int64_t>(range.rows) * range.columns;
  const int threads =
      cells < kParallelCells
          ? 1
          : std::min<int>(tile_columns,
                          std::clamp(std::thread::hardware_concurrency(), 1u, kMaxThreads));
  if (threads <= 1) {
    run(range);
    return;
  }
  std::vector<std::thread> workers;
  for (int t = 0; t < threads; ++t) {
    const int tile_begin = first_tile + tile_columns * t / threads;
    const int tile_end = first_tile + tile_columns * (t + 1) / threads;
    CellRange part = range;
    part.column0 = std::max(range.column0, tile_begin * kT);
    part.columns = std::min(range.column0 + range.columns, tile_end * kT) - part.column0;
    if (t + 1 < threads) {
      workers.emplace_back(run, part);
    } else {
      run(part);
    }
  }
  for (auto& w : workers) w.join();
}

std::vector<Layer> MapSnapshot::layers(const std::vector<LayerRequest>& requests,
                                       const CellRange& range, Unobserved unobserved) const {
  std::vector<Layer> out;
  std::vector<float*> data;
  out.reserve(requests.size());
  for (std::size_t b = 0; b < requests.size(); ++b) {
    out.emplace_back(range.rows, range.columns);
    data.push_back(out.back().data());
  }
  extract(requests, range, data, /*north_up=*/false, unobserved);
  return out;
}

Layer MapSnapshot::layer(const LayerRequest& request, const CellRange& range) const {
  return std::move(layers({request}, range).front());
}

void MapSnapshot::layerNorthUp(const LayerRequest& request, const CellRange& range,
                               float* north_up) const {
  extract({request}, range, {north_up}, /*north_up=*/true, Unobserved::kMasked);
}

}  // namespace regolith::mapping
