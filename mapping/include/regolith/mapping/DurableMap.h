#pragma once
// The live map and, when it has one, its write-ahead store as one object: what the service
// fuses into, resets and reopens. Every batch is written to the store before it is fused, so
// an acknowledged estimate survives a crash, and reopening replays the store over the prior
// so that the map comes back exactly as it was.

#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/mapping/MapStore.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::mapping {

struct DurableMapOptions {
  // A GeoTIFF prior (probability/<class> bands or a cost band, in the map's CRS) set before
  // replay, so that stored estimates refine it exactly as they did live. Empty: uniform prior.
  std::string prior_path;
  float prior_weight = 1.0f;
  // The SQLite store (MapStore). Empty: the map lives in memory only.
  std::string store_path;
  std::uint64_t max_store_bytes = 0;  // 0: no cap
};

// What open() did, for the start-up log.
struct DurableMapReport {
  std::uint64_t prior_cells = 0;
  std::uint64_t replayed = 0;  // observations from the store
  double replay_seconds = 0;
};

class DurableMap {
 public:
  // Sets the prior, opens the store and replays it into `map`, which must be fresh (nothing
  // fused). Errors name the step: the prior file, the store, a stored observation.
  static absl::StatusOr<std::unique_ptr<DurableMap>> open(std::shared_ptr<TerrainMap> map,
                                                          const DurableMapOptions& options,
                                                          DurableMapReport* report = nullptr);

  // Thins each observation's track (thinTrack, a quarter cell), drops those that miss the grid,
  // writes the rest to the store in one transaction and fuses them in order. Returns the cells
  // each entry updated (0 for a dropped one). A failed write fuses nothing and returns the
  // store's error (ResourceExhausted on a full disk), so nothing unstored is acknowledged.
  absl::StatusOr<std::vector<int>> fuseBatch(std::vector<MapStore::Entry>& entries);

  struct ResetResult {
    std::uint64_t map_version = 0;
    std::uint64_t observations_deleted = 0;
  };
  // Clears the store and returns the map to its prior, with no batch landing in between.
  absl::StatusOr<ResetResult> reset();

  bool durable() const { return store_ != nullptr; }
  std::uint64_t resets() const;
  const std::shared_ptr<TerrainMap>& map() const { return map_; }
  // The store, for its integrity check and counts; null for an in-memory map.
  const MapStore* store() const { return store_.get(); }

 private:
  DurableMap(std::shared_ptr<TerrainMap> map, std::unique_ptr<MapStore> store)
      : map_(std::move(map)), store_(std::move(store)) {}

  std::shared_ptr<TerrainMap> map_;
  std::unique_ptr<MapStore> store_;
  mutable std::mutex mutex_;  // one batch or reset at a time: store and map stay in step
  std::uint64_t resets_ = 0;
};

}  // namespace regolith::mapping
