#include "regolith/tuning/Study.h"

#include <fcntl.h>
#include <unistd.h>

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace regolith::tuning {
namespace fs = std::filesystem;
namespace {

constexpr const char* kRunsFile = "runs.jsonl";
constexpr const char* kStudyFile = "study.json";

std::uint64_t fnv1a(const std::string& s, std::uint64_t h = 1469598103934665603ULL) {
  for (unsigned char c : s) h = (h ^ c) * 1099511628211ULL;
  return h;
}

std::string runKey(const std::string& config_id, double budget) {
  return absl::StrFormat("%s@%.6g", config_id, budget);
}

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

bool sameVector(const Vector& a, const Vector& b) {
  if (a.size() != b.size()) return false;
  for (std::size_t i = 0; i < a.size(); ++i) {
    if (std::isnan(a[i]) != std::isnan(b[i])) return false;
    if (!std::isnan(a[i]) && std::abs(a[i] - b[i]) > 1e-9) return false;
  }
  return true;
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

// Appends one JSON line and makes it durable before the run counts as recorded.
class RunLog {
 public:
  absl::Status open(const std::string& path) {
    fd_ = ::open(path.c_str(), O_WRONLY | O_CREAT | O_APPEND | O_CLOEXEC, 0644);
    if (fd_ < 0) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot open for append"));
    path_ = path;
    return absl::OkStatus();
  }
  ~RunLog() {
    if (fd_ >= 0) ::close(fd_);
  }
  absl::Status append(const nlohmann::json& j) {
    const std::string line = j.dump() + "\n";
    if (::write(fd_, line.data(), line.size()) != static_cast<ssize_t>(line.size()) ||
        ::fsync(fd_) != 0) {
      return absl::DataLossError(absl::StrCat(path_, ": write failed"));
    }
    return absl::OkStatus();
  }

 private:
  int fd_ = -1;
  std::string path_;
};

}  // namespace

absl::StatusOr<Method> methodFromName(const std::string& name) {
  if (name == "bohb") return Method::kBohb;
  if (name == "hyperband") return Method::kHyperband;
  if (name == "random") return Method::kRandom;
  return absl::InvalidArgumentError(
      absl::StrCat("method '", name, "' is not bohb, hyperband or random"));
}

const char* methodName(Method m) {
  switch (m) {
    case Method::kBohb:
      return "bohb";
    case Method::kHyperband:
      return "hyperband";
    case Method::kRandom:
      return "random";
  }
  return "?";
}

nlohmann::json runJson(const RunRecord& r) {
  return {{"job", r.job},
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
}

absl::StatusOr<StudyResult> runStudy(const SearchSpace& space, const StudyOptions& o,
                                     const Objective& objective, std::ostream& progress) {
  if (auto s = space.validate(); !s.ok()) return s;
  if (o.iterations < 1) return absl::InvalidArgumentError("iterations must be >= 1");
  if (o.workers < 1) return absl::InvalidArgumentError("workers must be >= 1");
  if (o.out_dir.empty()) return absl::InvalidArgumentError("the study needs an output folder");
  auto brackets = hyperbandBrackets(o.min_budget, o.max_budget, o.eta);
  if (!brackets.ok()) return brackets.status();

  std::error_code ec;
  fs::create_directories(o.out_dir, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(o.out_dir, ": ", ec.message()));
  const auto identity = studyIdentity(space, o);
  const auto study_path = (fs::path(o.out_dir) / kStudyFile).string();
  if (fs::exists(study_path)) {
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
  } else {
    std::ofstream(study_path) << identity.dump(2) << "\n";
  }

  // Finished runs from an earlier, interrupted session.
  std::map<std::string, RunRecord> finished;
  const auto runs_path = (fs::path(o.out_dir) / kRunsFile).string();
  if (std::ifstream in(runs_path); in) {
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
        r.resumed = true;
        finished[runKey(r.config_id, r.budget)] = std::move(r);
      } catch (const std::exception& e) {
        // A crash can leave a half-written last line; anything else is corruption.
        if (last) {
          progress << absl::StrFormat(
              "note: %s line %d is incomplete (interrupted write); "
              "that run will be redone\n",
              runs_path, number);
          continue;
        }
        return absl::FailedPreconditionError(
            absl::StrCat(runs_path, " line ", number, ": corrupt record: ", e.what()));
      }
    }
  }
  if (!finished.empty()) {
    progress << absl::StrFormat("resuming the study in %s: %d finished runs found\n", o.out_dir,
                                finished.size());
  }
  RunLog log;
  if (auto s = log.open(runs_path); !s.ok()) return s;

  StudyResult result;
  std::mt19937_64 rng(o.seed);
  BohbSampler sampler(space, o.bohb);
  std::mutex mutex;
  double best_max = INFINITY;
  const auto start = std::chrono::steady_clock::now();

  const auto pastDeadline = [&] {
    return o.deadline && std::chrono::steady_clock::now() >= *o.deadline;
  };
  // Runs one rung's jobs on the workers; returns their records in job order (without the jobs
  // left unstarted at the deadline).
  const auto runRung = [&](std::vector<RunRecord> jobs) -> absl::StatusOr<std::vector<RunRecord>> {
    absl::Status failure;
    std::atomic<std::size_t> next{0};
    std::vector<char> skipped(jobs.size(), 0);
    const auto work = [&] {
      for (std::size_t i; (i = next.fetch_add(1)) < jobs.size();) {
        RunRecord& r = jobs[i];
        const auto key = runKey(r.config_id, r.budget);
        if (finished.find(key) == finished.end() && pastDeadline()) {
          skipped[i] = 1;
          continue;
        }
        if (const auto it = finished.find(key); it != finished.end()) {
          if (!sameVector(it->second.vector, r.vector)) {
            std::lock_guard lock(mutex);
            failure = absl::FailedPreconditionError(absl::StrCat(
                runs_path, ": run ", key, " has another configuration than this study's replay"));
            continue;
          }
          r.loss = it->second.loss, r.failed = it->second.failed, r.error = it->second.error;
          r.seconds = it->second.seconds, r.metrics = it->second.metrics;
          r.resumed = true;
          continue;
        }
        RunContext ctx{r.config_id, r.budget, fnv1a(key, o.seed),
                       std::abs(r.budget - o.max_budget) < 1e-9};
        const auto t0 = std::chrono::steady_clock::now();
        try {
          auto out = objective(r.config, ctx);
          if (!out.ok()) {
            r.failed = true, r.error = std::string(out.status().message());
          } else if (!std::isfinite(out->loss)) {
            r.failed = true, r.error = "loss is not finite";
            r.metrics = out->metrics;
          } else {
            r.loss = out->loss, r.metrics = out->metrics;
          }
        } catch (const std::exception& e) {
          r.failed = true, r.error = absl::StrCat("exception: ", e.what());
        }
        if (r.failed) r.loss = INFINITY;
        r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
        std::lock_guard lock(mutex);
        if (auto s = log.append(runJson(r)); !s.ok()) failure = s;
        progress << absl::StrFormat(
            "  [%s] it %d rung %d config %s budget %.3g: %s (%.1f s)\n",
            absl::FormatTime("%H:%M:%S", absl::Now(), absl::LocalTimeZone()), r.iteration, r.rung,
            r.config_id, r.budget,
            r.failed ? "FAILED: " + r.error : absl::StrFormat("loss %.4f", r.loss), r.seconds);
        progress.flush();
      }
    };
    std::vector<std::thread> threads;
    const int n = std::min<int>(o.workers, static_cast<int>(jobs.size()));
    for (int t = 1; t < n; ++t) threads.emplace_back(work);
    work();
    for (auto& t : threads) t.join();
    if (!failure.ok()) return failure;
    std::vector<RunRecord> done;
    for (std::size_t i = 0; i < jobs.size(); ++i) {
      if (skipped[i]) {
        result.stopped_at_deadline = true;
      } else {
        done.push_back(std::move(jobs[i]));
      }
    }
    return done;
  };

  // Records a rung's results in job order: the model and the anytime curve see them identically
  // whatever the finishing order was.
  const auto absorb = [&](const std::vector<RunRecord>& done) {
    for (const auto& r : done) {
      sampler.observe(r.vector, r.budget, r.loss, rng);
      result.total_epochs += r.budget;
      if (r.resumed) ++result.resumed_runs;
      result.runs.push_back(r);
      result.runs.back().job = static_cast<int>(result.runs.size()) - 1;
      if (std::abs(r.budget - o.max_budget) < 1e-9 && !r.failed && r.loss < best_max) {
        best_max = r.loss;
        result.incumbent = static_cast<int>(result.runs.size()) - 1;
      }
      result.best_loss_vs_epochs.emplace_back(result.total_epochs, best_max);
    }
  };

  const auto newConfigs = [&](int iteration, int count) {
    std::vector<RunRecord> jobs;
    for (int i = 0; i < count; ++i) {
      RunRecord r;
      r.iteration = iteration;
      r.config_id = absl::StrCat(iteration, "-", i);
      r.vector = o.method == Method::kBohb ? sampler.sample(rng, &r.model_based)
                                           : space.sampleUniform(rng);
      r.config = space.decode(r.vector);
      jobs.push_back(std::move(r));
    }
    return jobs;
  };

  if (o.method == Method::kRandom) {
    // The same total epochs as Hyperband's schedule, spent on full-budget runs.
    double total = 0;
    for (int it = 0; it < o.iterations; ++it)
      total += bracketOfIteration(*brackets, it).totalBudget();
    const int count = std::max(1, static_cast<int>(std::lround(total / o.max_budget)));
    progress << absl::StrFormat("random search: %d configurations at budget %.3g (%.0f epochs)\n",
                                count, o.max_budget, count * o.max_budget);
    auto jobs = newConfigs(0, count);
    for (auto& j : jobs) j.budget = o.max_budget;
    auto done = runRung(std::move(jobs));
    if (!done.ok()) return done.status();
    absorb(*done);
  } else {
    for (int it = 0; it < o.iterations && !result.stopped_at_deadline; ++it) {
      const Bracket& b = bracketOfIteration(*brackets, it);
      progress << absl::StrFormat("iteration %d/%d: bracket s = %d, %d configurations\n", it + 1,
                                  o.iterations, b.s, b.rungs[0].configs);
      auto jobs = newConfigs(it, b.rungs[0].configs);
      for (std::size_t k = 0; k < b.rungs.size(); ++k) {
        for (auto& j : jobs) j.budget = b.rungs[k].budget, j.rung = static_cast<int>(k);
        auto done = runRung(std::move(jobs));
        if (!done.ok()) return done.status();
        absorb(*done);
        if (k + 1 == b.rungs.size() || result.stopped_at_deadline) break;
        // Successive halving: the best of the runs that did not fail go on.
        std::vector<RunRecord> ok;
        for (const auto& r : *done) {
          if (!r.failed) ok.push_back(r);
        }
        std::stable_sort(ok.begin(), ok.end(),
                         [](const RunRecord& a, const RunRecord& b) { return a.loss < b.loss; });
        ok.resize(std::min<std::size_t>(ok.size(), b.rungs[k + 1].configs));
        for (auto& r : ok) {
          r.resumed = false, r.metrics = nlohmann::json::object(), r.error.clear();
          r.failed = false, r.loss = 0, r.seconds = 0;
        }
        jobs = std::move(ok);
        if (jobs.empty()) break;
      }
    }
  }
  if (result.stopped_at_deadline) progress << "study stopped at its deadline\n";
  progress << absl::StrFormat(
      "study done: %d runs (%d resumed), %.0f epochs, %.0f s; best loss at budget %.3g: %s\n",
      result.runs.size(), result.resumed_runs, result.total_epochs,
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), o.max_budget,
      result.incumbent >= 0
          ? absl::StrFormat("%.4f (config %s)", result.runs[result.incumbent].loss,
                            result.runs[result.incumbent].config_id)
          : "none");
  return result;
}

}  // namespace regolith::tuning
