#include "regolith/mapping/DurableMap.h"

#include <algorithm>
#include <chrono>

#include "absl/strings/str_cat.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {

absl::StatusOr<std::unique_ptr<DurableMap>> DurableMap::open(std::shared_ptr<TerrainMap> map,
                                                             const DurableMapOptions& options,
                                                             DurableMapReport* report) {
  DurableMapReport r;
  if (!options.prior_path.empty()) {
    auto cells = importPriorGeoTiff(*map, options.prior_path, options.prior_weight);
    if (!cells.ok()) return cells.status();
    r.prior_cells = *cells;
  }
  std::unique_ptr<MapStore> store;
  if (!options.store_path.empty()) {
    auto opened = MapStore::open(options.store_path, options.max_store_bytes);
    if (!opened.ok()) return opened.status();
    store = std::move(*opened);
    const auto t0 = std::chrono::steady_clock::now();
    auto replayed = store->replay(*map);
    if (!replayed.ok()) return replayed.status();
    r.replayed = *replayed;
    r.replay_seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  }
  if (report) *report = r;
  return std::unique_ptr<DurableMap>(new DurableMap(std::move(map), std::move(store)));
}

absl::StatusOr<std::vector<int>> DurableMap::fuseBatch(std::vector<MapStore::Entry>& entries) {
  const auto& grid = map_->geometry();
  std::vector<int> cells(entries.size(), 0);
  std::vector<MapStore::Entry> kept;
  std::vector<std::size_t> kept_index;
  for (std::size_t i = 0; i < entries.size(); ++i) {
    auto& track = entries[i].observation.track_m;
    track = thinTrack(track, grid.resolution_m / 4);
    const bool touches = std::any_of(track.begin(), track.end(), [&](const Eigen::Vector3d& p) {
      return grid.contains(p.head<2>());
    });
    if (!touches) continue;
    kept.push_back(std::move(entries[i]));
    kept_index.push_back(i);
  }
  if (kept.empty()) return cells;
  std::lock_guard lock(mutex_);
  // Write-ahead: on disk first, so a failed write leaves map and store as they were.
  if (store_) {
    if (auto s = store_->appendAll(kept); !s.ok()) return s;
  }
  for (std::size_t e = 0; e < kept.size(); ++e) {
    auto fused = map_->fuse(kept[e].observation);
    if (fused.ok()) {
      cells[kept_index[e]] = fused->cells_updated;
    } else if (fused.status().code() != absl::StatusCode::kOutOfRange) {
      return absl::InternalError(
          absl::StrCat("stored estimate could not be fused: ", fused.status().message()));
    }
  }
  return cells;
}

absl::StatusOr<DurableMap::ResetResult> DurableMap::reset() {
  std::lock_guard lock(mutex_);
  ResetResult result;
  if (store_) {
    auto count = store_->count();
    if (!count.ok()) return count.status();
    if (auto s = store_->clear(); !s.ok()) return s;
    result.observations_deleted = *count;
  }
  result.map_version = map_->reset();
  ++resets_;
  return result;
}

std::uint64_t DurableMap::resets() const {
  std::lock_guard lock(mutex_);
  return resets_;
}

}  // namespace regolith::mapping
