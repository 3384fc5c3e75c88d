#include "regolith/mapping/MapStore.h"

#include <sqlite3.h>

#include <cstring>

#include "absl/strings/str_cat.h"

namespace regolith::mapping {
namespace {

// 2 added observations.novel; a schema-1 store is upgraded in place when opened (its
// observations were never flagged).
constexpr int kSchemaVersion = 2;

struct Statement {
  sqlite3_stmt* stmt = nullptr;
  ~Statement() { sqlite3_finalize(stmt); }
};

absl::Status sqliteError(sqlite3* db, const std::string& path, const char* what) {
  const std::string message = absl::StrCat(path, ": ", what, ": ", sqlite3_errmsg(db));
  // A full disk (or the store's size cap) is a resource running out; everything else that
  // stops a write (read-only file or directory, I/O error) is a precondition the operator fixes.
  if (sqlite3_errcode(db) == SQLITE_FULL) {
    return absl::ResourceExhaustedError(
        absl::StrCat(message, " (disk or --max-store-mb full; nothing was stored)"));
  }
  return absl::FailedPreconditionError(message);
}

}  // namespace

std::vector<Eigen::Vector3d> thinTrack(const std::vector<Eigen::Vector3d>& track,
                                       double spacing_m) {
  if (track.empty()) return {};
  std::vector<Eigen::Vector3d> out = {track.front()};
  for (const auto& p : track) {
    if ((p.head<2>() - out.back().head<2>()).norm() >= spacing_m) out.push_back(p);
  }
  if (out.back() != track.back()) out.push_back(track.back());
  return out;
}

absl::StatusOr<std::unique_ptr<MapStore>> MapStore::open(const std::string& path,
                                                         std::uint64_t max_bytes) {
  sqlite3* db = nullptr;
  if (sqlite3_open_v2(path.c_str(), &db,
                      SQLITE_OPEN_READWRITE | SQLITE_OPEN_CREATE | SQLITE_OPEN_FULLMUTEX,
                      nullptr) != SQLITE_OK) {
    const std::string msg = db ? sqlite3_errmsg(db) : "out of memory";
    sqlite3_close(db);
    return absl::FailedPreconditionError(absl::StrCat(path, ": cannot open the map store: ", msg));
  }
  std::unique_ptr<MapStore> store(new MapStore(db, path));
  sqlite3_busy_timeout(db, 5000);
  const char* setup =
      "PRAGMA journal_mode=WAL;"
      "PRAGMA synchronous=FULL;"
      "CREATE TABLE IF NOT EXISTS meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);"
      "CREATE TABLE IF NOT EXISTS observations ("
      "  id INTEGER PRIMARY KEY AUTOINCREMENT,"
      "  rover_id TEXT NOT NULL,"
      "  end_time_ns INTEGER NOT NULL,"
      "  predictive_entropy REAL NOT NULL,"
      "  mutual_information REAL NOT NULL,"
      "  probabilities BLOB NOT NULL,"  // K float32
      "  track BLOB NOT NULL,"          // n x (x, y, z) float64 [m]
      "  novel INTEGER NOT NULL DEFAULT 0);";
  char* err = nullptr;
  if (sqlite3_exec(db, setup, nullptr, nullptr, &err) == SQLITE_OK && max_bytes > 0) {
    // A size cap: past it every write fails with SQLITE_FULL, as on a full disk.
    const std::string cap =
        absl::StrCat("PRAGMA max_page_count=", std::max<std::uint64_t>(8, max_bytes / 4096), ";");
    sqlite3_exec(db, cap.c_str(), nullptr, nullptr, &err);
  }
  if (err) {
    const std::string msg = err ? err : "unknown error";
    sqlite3_free(err);
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": cannot prepare the map store: ", msg));
  }
  const std::string version = absl::StrCat(kSchemaVersion);
  Statement put;
  sqlite3_prepare_v2(db, "INSERT OR IGNORE INTO meta (key, value) VALUES ('schema_version', ?)", -1,
                     &put.stmt, nullptr);
  sqlite3_bind_text(put.stmt, 1, version.c_str(), -1, SQLITE_TRANSIENT);
  if (sqlite3_step(put.stmt) != SQLITE_DONE)
    return sqliteError(db, path, "cannot write the schema version");
  Statement get;
  sqlite3_prepare_v2(db, "SELECT value FROM meta WHERE key = 'schema_version'", -1, &get.stmt,
                     nullptr);
  std::string found = sqlite3_step(get.stmt) == SQLITE_ROW
                          ? reinterpret_cast<const char*>(sqlite3_column_text(get.stmt, 0))
                          : "";
  if (found == "1") {
    const char* upgrade =
        "BEGIN IMMEDIATE;"
        "ALTER TABLE observations ADD COLUMN novel INTEGER NOT NULL DEFAULT 0;"
        "UPDATE meta SET value = '2' WHERE key = 'schema_version';"
        "COMMIT;";
    if (sqlite3_exec(db, upgrade, nullptr, nullptr, nullptr) != SQLITE_OK) {
      const auto failed = sqliteError(db, path, "cannot upgrade the map store from schema 1 to 2");
      sqlite3_exec(db, "ROLLBACK", nullptr, nullptr, nullptr);
      return failed;
    }
    found = version;
  }
  if (found != version) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": not a Regolith map store of schema ", version));
  }
  return store;
}

MapStore::~MapStore() { sqlite3_close(db_); }

absl::Status MapStore::append(const std::string& rover_id, const TerrainObservation& o) {
  return insert(rover_id, o);
}

absl::Status MapStore::appendAll(const std::vector<Entry>& entries) {
  if (entries.empty()) return absl::OkStatus();
  if (entries.size() == 1) return insert(entries[0].rover_id, entries[0].observation);
  if (sqlite3_exec(db_, "BEGIN IMMEDIATE", nullptr, nullptr, nullptr) != SQLITE_OK)
    return sqliteError(db_, path_, "cannot begin a transaction");
  for (const auto& e : entries) {
    if (auto s = insert(e.rover_id, e.observation); !s.ok()) {
      sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
      return s;
    }
  }
  if (sqlite3_exec(db_, "COMMIT", nullptr, nullptr, nullptr) != SQLITE_OK) {
    const auto s = sqliteError(db_, path_, "cannot commit the observations");
    sqlite3_exec(db_, "ROLLBACK", nullptr, nullptr, nullptr);
    return s;
  }
  return absl::OkStatus();
}

absl::Status MapStore::clear() {
  if (sqlite3_exec(db_, "DELETE FROM observations", nullptr, nullptr, nullptr) != SQLITE_OK)
    return sqliteError(db_, path_, "cannot clear the observations");
  return absl::OkStatus();
}

absl::Status MapStore::insert(const std::string& rover_id, const TerrainObservation& o) {
  Statement s;
  if (sqlite3_prepare_v2(
          db_,
          "INSERT INTO observations (rover_id, end_time_ns, predictive_entropy, mutual_information,"
          " probabilities, track, novel) VALUES (?, ?, ?, ?, ?, ?, ?)",
          -1, &s.stmt, nullptr) != SQLITE_OK) {
    return sqliteError(db_, path_, "cannot prepare an insert");
  }
  std::vector<double> track;
  track.reserve(o.track_m.size() * 3);
  for (const auto& p : o.track_m) track.insert(track.end(), {p.x(), p.y(), p.z()});
  sqlite3_bind_text(s.stmt, 1, rover_id.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_int64(s.stmt, 2, o.end_time_ns);
  sqlite3_bind_double(s.stmt, 3, o.predictive_entropy);
  sqlite3_bind_double(s.stmt, 4, o.mutual_information);
  sqlite3_bind_blob(s.stmt, 5, o.probabilities.data(),
                    static_cast<int>(o.probabilities.size() * sizeof(float)), SQLITE_TRANSIENT);
  sqlite3_bind_blob(s.stmt, 6, track.data(), static_cast<int>(track.size() * sizeof(double)),
                    SQLITE_TRANSIENT);
  sqlite3_bind_int(s.stmt, 7, o.novel ? 1 : 0);
  if (sqlite3_step(s.stmt) != SQLITE_DONE)
    return sqliteError(db_, path_, "cannot store the observation");
  return absl::OkStatus();
}

absl::StatusOr<std::uint64_t> MapStore::replay(TerrainMap& map) const {
  Statement s;
  sqlite3_prepare_v2(
      db_,
      "SELECT id, end_time_ns, predictive_entropy, mutual_information, probabilities, track,"
      " novel FROM observations ORDER BY id",
      -1, &s.stmt, nullptr);
  std::uint64_t n = 0;
  int rc;
  while ((rc = sqlite3_step(s.stmt)) == SQLITE_ROW) {
    TerrainObservation o;
    o.end_time_ns = sqlite3_column_int64(s.stmt, 1);
    o.predictive_entropy = static_cast<float>(sqlite3_column_double(s.stmt, 2));
    o.mutual_information = static_cast<float>(sqlite3_column_double(s.stmt, 3));
    const auto pb = static_cast<std::size_t>(sqlite3_column_bytes(s.stmt, 4));
    o.probabilities.resize(pb / sizeof(float));
    if (pb) std::memcpy(o.probabilities.data(), sqlite3_column_blob(s.stmt, 4), pb);
    const auto tb = static_cast<std::size_t>(sqlite3_column_bytes(s.stmt, 5));
    std::vector<double> track(tb / sizeof(double));
    if (tb) std::memcpy(track.data(), sqlite3_column_blob(s.stmt, 5), tb);
    for (std::size_t i = 0; i + 2 < track.size(); i += 3)
      o.track_m.emplace_back(track[i], track[i + 1], track[i + 2]);
    o.novel = sqlite3_column_int(s.stmt, 6) != 0;
    auto fused = map.fuse(o);
    if (!fused.ok() && fused.status().code() != absl::StatusCode::kOutOfRange) {
      return absl::DataLossError(
          absl::StrCat(path_, ": observation ", sqlite3_column_int64(s.stmt, 0),
                       " does not fit this map: ", fused.status().message()));
    }
    ++n;
  }
  if (rc != SQLITE_DONE) return sqliteError(db_, path_, "cannot read the observations");
  return n;
}

absl::StatusOr<std::uint64_t> MapStore::count() const {
  Statement s;
  sqlite3_prepare_v2(db_, "SELECT COUNT(*) FROM observations", -1, &s.stmt, nullptr);
  if (sqlite3_step(s.stmt) != SQLITE_ROW)
    return sqliteError(db_, path_, "cannot count the observations");
  return static_cast<std::uint64_t>(sqlite3_column_int64(s.stmt, 0));
}

absl::StatusOr<std::string> MapStore::integrityCheck() const {
  Statement s;
  sqlite3_prepare_v2(db_, "PRAGMA integrity_check", -1, &s.stmt, nullptr);
  std::string out;
  while (sqlite3_step(s.stmt) == SQLITE_ROW) {
    out += (out.empty() ? "" : "; ") +
           std::string(reinterpret_cast<const char*>(sqlite3_column_text(s.stmt, 0)));
  }
  return out;
}

}  // namespace regolith::mapping
