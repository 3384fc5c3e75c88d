#include "regolith/mapping/SnapshotLibrary.h"

#include <chrono>
#include <filesystem>
#include <fstream>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {
namespace fs = std::filesystem;

SnapshotLibrary::SnapshotLibrary(std::string directory) : directory_(std::move(directory)) {}

absl::Status SnapshotLibrary::validateName(absl::string_view name) {
  if (name.empty() || name.size() > 64) {
    return absl::InvalidArgumentError(
        absl::StrCat("snapshot name must have 1 to 64 characters, got ", name.size()));
  }
  if (name.front() == '.') {
    return absl::InvalidArgumentError("snapshot name must not start with '.'");
  }
  for (char c : name) {
    const bool ok = (c >= 'a' && c <= 'z') || (c >= 'A' && c <= 'Z') || (c >= '0' && c <= '9') ||
                    c == '.' || c == '_' || c == '-';
    if (!ok) {
      return absl::InvalidArgumentError(absl::StrCat(
          "snapshot name '", name, "' may only use letters, digits, '.', '_' and '-'"));
    }
  }
  return absl::OkStatus();
}

absl::StatusOr<SnapshotEntry> SnapshotLibrary::save(const std::string& name,
                                                    const MapSnapshot& snapshot, bool overwrite) {
  if (auto s = validateName(name); !s.ok()) return s;
  std::lock_guard lock(mutex_);
  std::error_code ec;
  fs::create_directories(directory_, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(directory_, ": ", ec.message()));
  const fs::path tif = fs::path(directory_) / (name + ".tif");
  const fs::path entry_path = fs::path(directory_) / (name + ".json");
  if (fs::exists(tif) && !overwrite) {
    return absl::AlreadyExistsError(
        absl::StrCat("snapshot '", name, "' exists; overwrite it explicitly"));
  }
  const fs::path aside = fs::path(directory_) / (name + ".tif.partial");
  if (auto s = writeGeoTiff(aside.string(), snapshot, snapshot.geometry().extent(), {}); !s.ok()) {
    fs::remove(aside, ec);
    return s;
  }
  SnapshotEntry e;
  e.name = name;
  e.map_version = snapshot.version();
  e.observed_cells = snapshot.observedCells();
  e.bytes = fs::file_size(aside);
  e.saved_unix_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                        std::chrono::system_clock::now().time_since_epoch())
                        .count();
  fs::rename(aside, tif, ec);
  if (ec) return absl::DataLossError(absl::StrCat(tif.string(), ": ", ec.message()));
  std::ofstream(entry_path) << nlohmann::json{{"name", e.name},
                                              {"map_version", e.map_version},
                                              {"observed_cells", e.observed_cells},
                                              {"bytes", e.bytes},
                                              {"saved_unix_ms", e.saved_unix_ms}}
                                   .dump()
                            << "\n";
  cache_.erase(name);
  return e;
}

absl::StatusOr<std::shared_ptr<const MapSnapshot>> SnapshotLibrary::load(
    const std::string& name) const {
  if (auto s = validateName(name); !s.ok()) return s;
  std::lock_guard lock(mutex_);
  if (const auto it = cache_.find(name); it != cache_.end()) return it->second;
  const fs::path tif = fs::path(directory_) / (name + ".tif");
  if (!fs::exists(tif)) return absl::NotFoundError(absl::StrCat("no snapshot named '", name, "'"));
  auto snapshot = readSnapshotGeoTiff(tif.string());
  if (!snapshot.ok()) return snapshot.status();
  cache_[name] = *snapshot;
  return *snapshot;
}

absl::StatusOr<std::vector<SnapshotEntry>> SnapshotLibrary::list() const {
  std::vector<SnapshotEntry> out;
  std::error_code ec;
  if (!fs::exists(directory_)) return out;
  for (const auto& f : fs::directory_iterator(directory_, ec)) {
    if (f.path().extension() != ".json") continue;
    try {
      nlohmann::json j;
      std::ifstream(f.path()) >> j;
      SnapshotEntry e;
      e.name = j.at("name").get<std::string>();
      e.map_version = j.at("map_version").get<std::uint64_t>();
      e.observed_cells = j.at("observed_cells").get<std::uint64_t>();
      e.bytes = j.at("bytes").get<std::uint64_t>();
      e.saved_unix_ms = j.at("saved_unix_ms").get<std::int64_t>();
      if (fs::exists(fs::path(directory_) / (e.name + ".tif"))) out.push_back(e);
    } catch (const std::exception& ex) {
      return absl::DataLossError(
          absl::StrCat(f.path().string(), ": corrupt snapshot entry: ", ex.what()));
    }
  }
  if (ec) return absl::PermissionDeniedError(absl::StrCat(directory_, ": ", ec.message()));
  std::sort(out.begin(), out.end(),
            [](const auto& a, const auto& b) { return a.saved_unix_ms < b.saved_unix_ms; });
  return out;
}

}  // namespace regolith::mapping
