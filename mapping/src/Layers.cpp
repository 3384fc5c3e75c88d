// Derived values of cells: one cell (MapSnapshot::value) and layers over a cell range, the
// extraction behind GetMap, exports, the octree and the planner's cost field.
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

// The derived value of one cell, observed or not: the one definition behind MapSnapshot::value()
// and the block extraction. plane(p) reads plane p of the cell, cost(k) class k's cost; sum is
// the cell's total evidence (sum of alpha).
template <class Plane, class Cost>
float derive(const LayerRequest& request, const Plane& plane, const Cost& cost, float sum, int K,
             float prior_alpha) {
  const auto alpha = [&](int k) { return plane(CellStore::kAlpha + k); };
  switch (request.kind) {
    case LayerKind::kObservationCount:
      return plane(CellStore::kCount);
    case LayerKind::kCost: {
      float weighted = 0;
      for (int k = 0; k < K; ++k) weighted += alpha(k) * cost(k);
      return weighted / sum;
    }
    case LayerKind::kRiskCost: {
      float m = 0, m2 = 0;
      for (int k = 0; k < K; ++k) {
        const float p = alpha(k) / sum;
        m += p * cost(k), m2 += p * cost(k) * cost(k);
      }
      return m + std::sqrt(std::max(0.f, m2 - m * m));
    }
    case LayerKind::kEntropy: {
      float h = 0;
      for (int k = 0; k < K; ++k) {
        const float p = alpha(k) / sum;
        if (p > 0) h -= p * std::log(p);
      }
      return h;
    }
    case LayerKind::kClassProbability:
      return alpha(request.class_index) / sum;
    case LayerKind::kArgmaxClass: {
      int best = 0;
      for (int k = 1; k < K; ++k) {
        if (alpha(k) > alpha(best)) best = k;
      }
      return static_cast<float>(best);
    }
    case LayerKind::kEpistemic:
      return static_cast<float>(K) * prior_alpha / sum;
    case LayerKind::kElevation:
      return plane(CellStore::kElevationSum) / plane(CellStore::kWeight);
    case LayerKind::kClassifierEntropy:
      return plane(CellStore::kEntropySum) / plane(CellStore::kCount);
    case LayerKind::kMutualInformation:
      return plane(CellStore::kMutualInfoSum) / plane(CellStore::kCount);
    case LayerKind::kLastUpdate:
      return plane(CellStore::kLastUpdate);
    case LayerKind::kNovelty:
      return plane(CellStore::kNovelWeight) / plane(CellStore::kWeight);
  }
  return kNaN;
}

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
    const auto cost = [&](int k) { return costs[k]; };
    b.forEachCell([&](int i, const float* cell) {
      v[i] = derive(
          request, [cell](int p) { return cell[p * kS]; }, cost, sum[i], classes, prior_alpha);
    });
  }
};

}  // namespace

float MapSnapshot::value(const LayerRequest& request, const CellStore::CellRef& cell) const {
  const int K = classes();
  float sum = 0;
  for (int k = 0; k < K; ++k) sum += cell[CellStore::kAlpha + k];
  return derive(
      request, [&cell](int p) { return cell[p]; },
      [this](int k) { return static_cast<float>(catalogue_.classes()[k].cost); }, sum, K,
      priorAlpha());
}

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
