#pragma once
// The study folder's files (tuning-internal): study.json says which study the folder holds,
// runs.jsonl keeps every finished run so a killed study resumes without redoing any.

#include <cstdint>
#include <map>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/tuning/SearchSpace.h"
#include "regolith/tuning/Study.h"

namespace regolith::tuning {

inline constexpr const char* kRunsFile = "runs.jsonl";

// FNV-1a of `s`: run seeds derived from the study seed and the run's key.
std::uint64_t fnv1a(const std::string& s, std::uint64_t h = 1469598103934665603ULL);
// "<config id>@<budget>": a run's identity across sessions.
std::string runKey(const std::string& config_id, double budget);
// Equal within 1e-9, NaN (an inactive parameter) equal to NaN.
bool sameVector(const Vector& a, const Vector& b);

// Appends one JSON line and makes it durable (fsync) before the run counts as recorded.
class RunLog {
 public:
  RunLog() = default;
  RunLog(const RunLog&) = delete;
  RunLog& operator=(const RunLog&) = delete;
  ~RunLog();
  absl::Status open(const std::string& path);
  absl::Status append(const nlohmann::json& j);

 private:
  int fd_ = -1;
  std::string path_;
};

// Creates the folder and its study.json, or checks that the one there is this study's
// (FailedPrecondition otherwise: use a new folder).
absl::Status claimFolder(const SearchSpace& space, const StudyOptions& options);

// Finished runs from an earlier, interrupted session, by runKey. A half-written last line (a
// crash mid-write) is dropped with a note on `progress`; anything else unreadable is
// FailedPrecondition naming the line.
absl::StatusOr<std::map<std::string, RunRecord>> finishedRuns(const std::string& runs_path,
                                                              std::ostream& progress);

}  // namespace regolith::tuning
