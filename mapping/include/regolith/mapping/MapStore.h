#pragma once
// Durable storage of the map as the sequence of fused observations, in SQLite (WAL mode,
// synchronous FULL): an observation is on disk once append() returns, and replaying the
// sequence into an empty map with the same geometry rebuilds it exactly (fusion is
// deterministic and order-preserving).

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/mapping/TerrainMap.h"

struct sqlite3;

namespace regolith::mapping {

class MapStore {
 public:
  // Creates or opens <path>. FailedPrecondition when the file cannot be opened or written
  // (read-only directory), InvalidArgument when it is not a Regolith map store. `max_bytes`
  // (0: none) caps the file: writes past it fail with ResourceExhausted, as on a full disk.
  static absl::StatusOr<std::unique_ptr<MapStore>> open(const std::string& path,
                                                        std::uint64_t max_bytes = 0);
  ~MapStore();
  MapStore(const MapStore&) = delete;
  MapStore& operator=(const MapStore&) = delete;

  // Appends one observation (as fused) durably. ResourceExhausted when the disk (or the cap) is
  // full, FailedPrecondition when the write fails otherwise; the caller must then not
  // acknowledge the estimate.
  absl::Status append(const std::string& rover_id, const TerrainObservation& observation);
  // Appends several observations in one transaction (one disk sync for all: group commit);
  // either all are stored or none.
  struct Entry {
    std::string rover_id;
    TerrainObservation observation;
  };
  absl::Status appendAll(const std::vector<Entry>& entries);
  // Deletes every stored observation (the map's reset), durably.
  absl::Status clear();
  // Fuses every stored observation, in order, into `map`; returns how many.
  absl::StatusOr<std::uint64_t> replay(TerrainMap& map) const;
  absl::StatusOr<std::uint64_t> count() const;
  // SQLite's integrity check: "ok" or the problems it found.
  absl::StatusOr<std::string> integrityCheck() const;

 private:
  absl::Status insert(const std::string& rover_id, const TerrainObservation& observation);
  explicit MapStore(sqlite3* db, std::string path) : db_(db), path_(std::move(path)) {}
  sqlite3* db_;
  std::string path_;
};

// The track thinned to points at least `spacing_m` apart (first and last kept): what fusion
// uses, and what the store keeps. Thinning a thinned track changes nothing.
std::vector<Eigen::Vector3d> thinTrack(const std::vector<Eigen::Vector3d>& track, double spacing_m);

}  // namespace regolith::mapping
