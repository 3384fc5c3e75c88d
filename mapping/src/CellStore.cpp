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

}  // namespace regolith::mapping
