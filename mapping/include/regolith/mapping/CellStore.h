#pragma once
// Sparse, tiled storage of the map's per-cell evidence. Tiles of kTileSize x kTileSize cells are
// allocated on the first write into them, so memory grows with the ground visited, not with the
// map's extent; a cell never written reads as the prior (alpha = prior_alpha, all else 0).
// Copies share tiles and the first write into a shared tile copies that tile only
// (copy-on-write), so a snapshot costs one pointer per visited tile.

#include <cstdint>
#include <memory>
#include <unordered_map>
#include <vector>

#include "regolith/mapping/Grid.h"

namespace regolith::mapping {

class CellStore {
 public:
  static constexpr int kTileSize = 32;  // cells; 8 m at 0.25 m
  static constexpr int kStride = kTileSize * kTileSize;
  // Per-cell planes; the Dirichlet evidence of class k is plane kAlpha + k.
  enum Plane : int {
    kCount = 0,      // estimates fused
    kWeight,         // sum of fusion weights
    kElevationSum,   // sum of w * z [m]
    kEntropySum,     // sum of the classifier's predictive entropy [nats]
    kMutualInfoSum,  // sum of the classifier's mutual information [nats]
    kLastUpdate,     // end time of the latest estimate, seconds after the map's time epoch
    kNovelWeight,    // sum of the fusion weights of estimates flagged novel
    kAlpha,
  };

  CellStore(int classes, float prior_alpha);

  int classes() const { return classes_; }
  float priorAlpha() const { return prior_alpha_; }
  int planes() const { return kAlpha + classes_; }
  float defaultValue(int plane) const { return plane >= kAlpha ? prior_alpha_ : 0.f; }

  // A cell's planes for reading: plane p is base[p * kStride]; base is null for a cell in a tile
  // never written (all planes at their defaults).
  struct CellRef {
    const float* base = nullptr;
    const CellStore* store = nullptr;
    float operator[](int plane) const {
      return base ? base[plane * kStride] : store->defaultValue(plane);
    }
  };
  CellRef cell(const Index& i) const;
  float get(const Index& i, int plane) const { return cell(i)[plane]; }

  // Plane 0 of a cell for writing (plane p at [p * kStride]); allocates or unshares its tile.
  float* mutableCell(const Index& i);

  // Calls f(const float* tile_or_null, tile_row0, tile_column0, r0, r1, c0, c1) for every tile
  // overlapping `range`, with [r0, r1) x [c0, c1) the overlap in map indices; cell (r, c) of a
  // tile is at tile[(r - tile_row0) * kTileSize + (c - tile_column0)] (+ plane * kStride).
  template <class F>
  void forEachBlock(const CellRange& range, F&& f) const;

  // A tile's position in tile units: it holds map rows [row * kTileSize, (row + 1) * kTileSize).
  struct TileKey {
    int row = 0;
    int column = 0;
    bool operator==(const TileKey& o) const { return row == o.row && column == o.column; }
  };
  // Tiles whose contents may differ from `before`'s: written since `before` was copied from
  // this store (copy-on-write gives them new storage), added, or dropped. Cost: one lookup per
  // tile of either store, no cell is read. Sorted by row, then column.
  std::vector<TileKey> changedTiles(const CellStore& before) const;

  std::size_t tileCount() const { return tiles_.size(); }
  std::size_t bytes() const;
  std::uint64_t observedCells() const;

 private:
  struct Tile {
    std::vector<float> data;  // planes x kStride
  };
  static std::int64_t key(int tile_row, int tile_column) {
    return (static_cast<std::int64_t>(tile_row) << 32) | static_cast<std::uint32_t>(tile_column);
  }
  const Tile* find(int tile_row, int tile_column) const {
    const auto it = tiles_.find(key(tile_row, tile_column));
    return it == tiles_.end() ? nullptr : it->second.get();
  }

  int classes_;
  float prior_alpha_;
  std::unordered_map<std::int64_t, std::shared_ptr<Tile>> tiles_;
};

template <class F>
void CellStore::forEachBlock(const CellRange& range, F&& f) const {
  const int r_end = range.row0 + range.rows, c_end = range.column0 + range.columns;
  for (int tr = range.row0 / kTileSize; tr * kTileSize < r_end; ++tr) {
    for (int tc = range.column0 / kTileSize; tc * kTileSize < c_end; ++tc) {
      const Tile* tile = find(tr, tc);
      f(tile ? tile->data.data() : nullptr, tr * kTileSize, tc * kTileSize,
        std::max(range.row0, tr * kTileSize), std::min(r_end, (tr + 1) * kTileSize),
        std::max(range.column0, tc * kTileSize), std::min(c_end, (tc + 1) * kTileSize));
    }
  }
}

}  // namespace regolith::mapping
