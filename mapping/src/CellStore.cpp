#include "regolith/mapping/CellStore.h"

#include <algorithm>

namespace regolith::mapping {

CellStore::CellStore(int classes, float prior_alpha)
    : classes_(classes), prior_alpha_(prior_alpha) {}

CellStore::CellRef CellStore::cell(const Index& i) const {
  const int tr = i.row / kTileSize, tc = i.column / kTileSize;
  const Tile* tile = find(tr, tc);
  if (!tile) return {nullptr, this};
  return {tile->data.data() + (i.row - tr * kTileSize) * kTileSize + (i.column - tc * kTileSize),
          this};
}

float* CellStore::mutableCell(const Index& i) {
  const int tr = i.row / kTileSize, tc = i.column / kTileSize;
  auto& slot = tiles_[key(tr, tc)];
  if (!slot) {
    slot = std::make_shared<Tile>();
    slot->data.resize(static_cast<std::size_t>(planes()) * kStride);
    for (int p = 0; p < planes(); ++p) {
      std::fill_n(slot->data.begin() + static_cast<std::ptrdiff_t>(p) * kStride, kStride,
                  defaultValue(p));
    }
  } else if (slot.use_count() > 1) {
    slot = std::make_shared<Tile>(*slot);  // shared with a snapshot: copy this tile only
  }
  return slot->data.data() + (i.row - tr * kTileSize) * kTileSize + (i.column - tc * kTileSize);
}

std::size_t CellStore::bytes() const {
  return tiles_.size() *
         (sizeof(Tile) + static_cast<std::size_t>(planes()) * kStride * sizeof(float) +
          sizeof(std::shared_ptr<Tile>) + sizeof(std::int64_t) + 2 * sizeof(void*));
}

std::uint64_t CellStore::observedCells() const {
  std::uint64_t n = 0;
  for (const auto& [k, tile] : tiles_) {
    n += static_cast<std::uint64_t>(std::count_if(tile->data.begin(), tile->data.begin() + kStride,
                                                  [](float c) { return c > 0; }));
  }
  return n;
}

std::vector<CellStore::TileKey> CellStore::changedTiles(const CellStore& before) const {
  std::vector<TileKey> out;
  const auto keyOf = [](std::int64_t k) {
    return TileKey{static_cast<int>(k >> 32), static_cast<int>(static_cast<std::uint32_t>(k))};
  };
  for (const auto& [k, tile] : tiles_) {
    const auto it = before.tiles_.find(k);
    if (it == before.tiles_.end() || it->second != tile) out.push_back(keyOf(k));
  }
  for (const auto& [k, tile] : before.tiles_) {
    if (tiles_.find(k) == tiles_.end()) out.push_back(keyOf(k));
  }
  std::sort(out.begin(), out.end(), [](const TileKey& a, const TileKey& b) {
    return a.row != b.row ? a.row < b.row : a.column < b.column;
  });
  return out;
}

}  // namespace regolith::mapping
