#pragma once
// Named map snapshots on disk ("load yesterday's map" for rehearsal): each is a full GeoTIFF
// export (<dir>/<name>.tif, every layer, so GIS tools open it and planning rebuilds it exactly
// as `regolith plan --map` does) plus a small <name>.json entry. Names are 1-64 characters of
// [A-Za-z0-9._-], not starting with '.', so a name can never leave the directory.

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "absl/strings/string_view.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::mapping {

struct SnapshotEntry {
  std::string name;
  std::uint64_t map_version = 0;
  std::uint64_t observed_cells = 0;
  std::uint64_t bytes = 0;
  std::int64_t saved_unix_ms = 0;
};

class SnapshotLibrary {
 public:
  explicit SnapshotLibrary(std::string directory);

  // InvalidArgument naming the rule the name breaks.
  static absl::Status validateName(absl::string_view name);

  // AlreadyExists unless `overwrite`; the file appears atomically (written aside, renamed).
  absl::StatusOr<SnapshotEntry> save(const std::string& name, const MapSnapshot& snapshot,
                                     bool overwrite);
  // NotFound for an unknown name. Loaded snapshots are cached until overwritten.
  absl::StatusOr<std::shared_ptr<const MapSnapshot>> load(const std::string& name) const;
  absl::StatusOr<std::vector<SnapshotEntry>> list() const;

 private:
  std::string directory_;
  mutable std::mutex mutex_;
  mutable std::map<std::string, std::shared_ptr<const MapSnapshot>> cache_;
};

}  // namespace regolith::mapping
