// The study folder's files: study.json (what study it holds) and runs.jsonl (every finished
// run, one JSON line each, fsync'd before it counts).
#include "StudyFiles.h"

#include <fcntl.h>
#include <unistd.h>

#include <cmath>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace regolith::tuning {
namespace fs = std::filesystem;
namespace {

constexpr const char* kStudyFile = "study.json";

nlohmann::json vectorJson(const Vector& v) {
  auto a = nlohmann::json::array();
  for (double x : v) a.push_back(std::isnan(x) ? nlohmann::json(nullptr) : nlohmann::json(x));
  return a;
}

Vector vectorFromJson(const nlohmann::json& a) {
  Vector v;
  for (const auto& x : a) v.push_back(x.is_null() ? std::nan("") : x.get<double>());
  return v;
}

nlohmann::json configJson(const Config& c) {
  nlohmann::json j = nlohmann::json::object();
  for (const auto& [k, v] : c.numbers) j[k] = v;
  for (const auto& [k, v] : c.categories) j[k] = v;
  return j;
}

nlohmann::json studyIdentity(const SearchSpace& space, const StudyOptions& o) {
  auto params = nlohmann::json::array();
  for (const auto& p : space.parameters()) {
    params.push_back({{"name", p.name},
                      {"type", parameterTypeName(p.type)},
                      {"low", p.low},
                      {"high", p.high},
                      {"choices", p.choices},
                      {"parent", p.parent},
                      {"at_least", p.parent_at_least}});
  }
  // Iterations and workers may change between sessions: a study can be extended.
  return {{"method", methodName(o.method)},
          {"min_budget", o.min_budget},
          {"max_budget", o.max_budget},
          {"eta", o.eta},
          {"seed", o.seed},
          {"space", params}};
}

}  // namespace

std::uint64_t fnv1a(const std::string& s, std::uint64_t h) {
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
  return h;
}

std::string runKey(const std::string& config_id, double budget) {
  return absl::StrFormat("%s@%.6g", config_id, budget);
}

bool sameVector(const Vector& a, const Vector& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::isnan(a[i]) != std::isnan(b[i])) return false;
    if (!std::isnan(a[i]) && std::abs(a[i] - b[i]) > 1e-9) return false;
  }
  return true;
}

absl::Status RunLog::open(const std::string& path) {
  fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
  if (fd_ < 0) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot open for append"));
  path_ = path;
  return absl::OkStatus();
}

RunLog::~RunLog() {
  if (fd_ >= 0) ::close(fd_);
}

absl::Status RunLog::append(const nlohmann::json& j) {
  const std::string line = j.dump() + "\n";
  if (::write(fd_, line.data(), line.size()) != static_cast<ssize_t>(line.size()) ||
      ::fsync(fd_) != 0) {
    return absl::DataLossError(absl::StrCat(path_, ": write failed"));
  }
  return absl::OkStatus();
}

nlohmann::json runJson(const RunRecord& r) {
  nlohmann::json j = {{"job", r.job},
                      {"iteration", r.iteration},
                      {"rung", r.rung},
                      {"config_id", r.config_id},
                      {"budget", r.budget},
                      {"loss", r.failed ? nlohmann::json(nullptr) : nlohmann::json(r.loss)},
                      {"failed", r.failed},
                      {"error", r.error},
                      {"model_based", r.model_based},
                      {"seconds", r.seconds},
                      {"vector", vectorJson(r.vector)},
                      {"config", configJson(r.config)},
                      {"metrics", r.metrics}};
  if (!r.lost_attempts.empty()) j["lost_attempts"] = r.lost_attempts;
  return j;
}

// The study folder's identity (study.json): a folder holds one study, written on first use.
absl::Status claimFolder(const SearchSpace& space, const StudyOptions& o) {
  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(o.out_dir, ": ", ec.message()));
  const auto identity = studyIdentity(space, o);
  const auto study_path = (fs::path(o.out_dir) / kStudyFile).string();
  if (!fs::exists(study_path)) {
    std::ofstream(study_path) << identity.dump(2) << "\n";
    return absl::OkStatus();
  }
  nlohmann::json stored;
  try {
    std::ifstream(study_path) >> stored;
  } catch (const std::exception& e) {
    return absl::FailedPreconditionError(absl::StrCat(study_path, ": corrupt: ", e.what()));
  }
  if (stored != identity) {
    return absl::FailedPreconditionError(
        absl::StrCat(o.out_dir,
                     " holds another study (method, budgets, eta, seed or search "
                     "space differ); use a new --out"));
  }
  return absl::OkStatus();
}

// Finished runs from an earlier, interrupted session, by runKey. A half-written last line (a
// crash mid-write) is dropped with a note; anything else unreadable is corruption.
absl::StatusOr<std::map<std::string, RunRecord>> finishedRuns(const std::string& runs_path,
                                                              std::ostream& progress) {
  std::map<std::string, RunRecord> finished;
  std::ifstream in(runs_path);
  if (!in) return finished;
  std::string line;
  int number = 0;
  while (std::getline(in, line)) {
    ++number;
    if (line.empty()) continue;
    const bool last = in.peek() == EOF;
    try {
      const auto j = nlohmann::json::parse(line);
      RunRecord r;
      r.config_id = j.at("config_id").get<std::string>();
      r.budget = j.at("budget").get<double>();
      r.failed = j.at("failed").get<bool>();
      r.loss = r.failed ? INFINITY : j.at("loss").get<double>();
      r.error = j.value("error", "");
      r.model_based = j.value("model_based", false);
      r.seconds = j.value("seconds", 0.0);
      r.vector = vectorFromJson(j.at("vector"));
      r.metrics = j.value("metrics", nlohmann::json::object());
      r.lost_attempts = j.value("lost_attempts", nlohmann::json::array());
      r.resumed = true;
      finished[runKey(r.config_id, r.budget)] = std::move(r);
    } catch (const std::exception& e) {
      if (last) {
        progress << absl::StrFormat(
            "note: %s line %d is incomplete (interrupted write); that run will be redone\n",
            runs_path, number);
        continue;
      }
      return absl::FailedPreconditionError(
          absl::StrCat(runs_path, " line ", number, ": corrupt record: ", e.what()));
    }
  }
  return finished;
}

}  // namespace regolith::tuning
