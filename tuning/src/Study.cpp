#include "regolith/tuning/Study.h"

#include <algorithm>
#include <atomic>
#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <memory>
#include <sstream>
#include <thread>

#include "StudyFiles.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace regolith::tuning {
namespace fs = std::filesystem;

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

namespace {

// One study's schedule run to its end (or deadline): rungs of jobs on the workers, results
// absorbed in job order so that the model and the curve do not depend on finishing order.
class StudyRunner {
 public:
  StudyRunner(const SearchSpace& space, const StudyOptions& o, const Objective& objective,
              std::ostream& progress, std::map<std::string, RunRecord> finished,
              std::string runs_path)
      : space_(space),
        o_(o),
        progress_(progress),
        finished_(std::move(finished)),
        runs_path_(std::move(runs_path)),
        rng_(o.seed),
        sampler_(space, o.bohb),
        own_executor_(o.executor ? nullptr : threadExecutor(objective, o.workers)),
        executor_(o.executor ? o.executor : own_executor_.get()) {}

  absl::Status openLog() { return log_.open(runs_path_); }

  // The same total epochs as Hyperband's schedule, spent on full-budget runs.
  absl::Status runRandom(const std::vector<Bracket>& brackets) {
    double total = 0;
    for (int it = 0; it < o_.iterations; ++it)
      total += bracketOfIteration(brackets, it).totalBudget();
    const int count = std::max(1, static_cast<int>(std::lround(total / o_.max_budget)));
    progress_ << absl::StrFormat("random search: %d configurations at budget %.3g (%.0f epochs)\n",
                                 count, o_.max_budget, count * o_.max_budget);
    schedule_epochs_ = count * o_.max_budget;
    auto jobs = newConfigs(0, count);
    for (auto& j : jobs) j.budget = o_.max_budget;
    auto done = runRung(std::move(jobs));
    if (!done.ok()) return done.status();
    absorb(*done);
    return absl::OkStatus();
  }

  absl::Status runHyperband(const std::vector<Bracket>& brackets) {
    for (int it = 0; it < o_.iterations; ++it)
      schedule_epochs_ += bracketOfIteration(brackets, it).totalBudget();
    for (int it = 0; it < o_.iterations && !result_.stopped_at_deadline; ++it) {
      const Bracket& b = bracketOfIteration(brackets, it);
      progress_ << absl::StrFormat("iteration %d/%d: bracket s = %d, %d configurations\n", it + 1,
                                   o_.iterations, b.s, b.rungs[0].configs);
      if (auto s = runBracket(b, newConfigs(it, b.rungs[0].configs)); !s.ok()) return s;
    }
    return absl::OkStatus();
  }

  StudyResult& result() { return result_; }

 private:
  bool pastDeadline() const {
    return o_.deadline && std::chrono::steady_clock::now() >= *o_.deadline;
  }
  double secondsToDeadline() const {
    return std::chrono::duration<double>(*o_.deadline - std::chrono::steady_clock::now()).count();
  }

  // How long run `r` should take [s]: its configuration's pace at an earlier rung of this
  // session, or else the pace of every run evaluated in this session, per epoch of budget; 0
  // before any run has been timed.
  double predictedSeconds(const RunRecord& r) const {
    for (auto it = result_.runs.rbegin(); it != result_.runs.rend(); ++it) {
      if (it->config_id == r.config_id && !it->resumed && it->budget > 0 && it->seconds > 0)
        return it->seconds / it->budget * r.budget;
    }
    return epochs_run_ > 0 ? seconds_run_ / epochs_run_ * r.budget : 0.0;
  }

  std::vector<RunRecord> newConfigs(int iteration, int count) {
    std::vector<RunRecord> jobs;
    for (int i = 0; i < count; ++i) {
      RunRecord r;
      r.iteration = iteration;
      r.config_id = absl::StrCat(iteration, "-", i);
      r.vector = o_.method == Method::kBohb ? sampler_.sample(rng_, &r.model_based)
                                            : space_.sampleUniform(rng_);
      r.config = space_.decode(r.vector);
      jobs.push_back(std::move(r));
    }
    return jobs;
  }

  // Successive halving through the bracket's rungs: the best runs that did not fail go on.
  absl::Status runBracket(const Bracket& b, std::vector<RunRecord> jobs) {
    bracket_cut_ = false;
    for (std::size_t k = 0; k < b.rungs.size(); ++k) {
      for (auto& j : jobs) j.budget = b.rungs[k].budget, j.rung = static_cast<int>(k);
      auto done = runRung(std::move(jobs));
      if (!done.ok()) return done.status();
      absorb(*done);
      if (k + 1 == b.rungs.size() || result_.stopped_at_deadline || bracket_cut_) break;
      std::vector<RunRecord> ok;
      for (const auto& r : *done) {
        if (!r.failed) ok.push_back(r);
      }
      std::stable_sort(ok.begin(), ok.end(),
                       [](const RunRecord& x, const RunRecord& y) { return x.loss < y.loss; });
      ok.resize(std::min<std::size_t>(ok.size(), b.rungs[k + 1].configs));
      for (auto& r : ok) {
        r.resumed = false, r.metrics = nlohmann::json::object(), r.error.clear();
        r.failed = false, r.loss = 0, r.seconds = 0;
        r.lost_attempts = nlohmann::json::array();
      }
      jobs = std::move(ok);
      if (jobs.empty()) break;
    }
    return absl::OkStatus();
  }

  // Runs one rung's jobs on the executor; returns their records in job order (without the jobs
  // left unstarted at the deadline).
  absl::StatusOr<std::vector<RunRecord>> runRung(std::vector<RunRecord> jobs) {
    std::vector<char> settled(jobs.size(), 0), not_started(jobs.size(), 0);
    std::vector<RunRequest> requests;
    std::vector<std::size_t> request_job;
    double queued_s = 0;  // predicted seconds of the requests ahead, over every worker
    int past_deadline = 0;
    for (std::size_t i = 0; i < jobs.size(); ++i) {
      RunRecord& r = jobs[i];
      const auto key = runKey(r.config_id, r.budget);
      if (const auto it = finished_.find(key); it != finished_.end()) {
        if (auto s = replay(it->second, r); !s.ok()) return s;
        settled[i] = 1;
        continue;
      }
      // A run predicted to end past the deadline is not started: waiting for it would overrun
      // the budget by its whole length (a 30-epoch run begun 7 min before a fit's deadline
      // took 11).
      const double predicted_s = predictedSeconds(r);
      if (o_.deadline && predicted_s > 0) {
        const double end_s = queued_s / o_.workers + predicted_s;
        if (end_s > secondsToDeadline()) {
          ++past_deadline;
          not_started[i] = 1;
          continue;
        }
        queued_s += predicted_s;
      }
      requests.push_back({r.config,
                          {r.config_id, r.budget, fnv1a(key, o_.seed),
                           std::abs(r.budget - o_.max_budget) < 1e-9}});
      request_job.push_back(i);
    }
    absl::Status logged;
    const auto finished = [&](std::size_t q, RunResult result) {
      const std::size_t i = request_job[q];
      record(jobs[i], std::move(result));
      settled[i] = 1;
      if (auto s = log_.append(runJson(jobs[i])); !s.ok()) logged = s;
    };
    rung_epochs_ = 0;
    if (!requests.empty()) {
      if (auto s = executor_->evaluate(requests, finished, [this] { return !pastDeadline(); });
          !s.ok()) {
        return s;
      }
    }
    if (!logged.ok()) return logged;
    if (past_deadline > 0) {
      progress_ << absl::StrFormat(
          "  %d run(s) not started: at this study's pace they would end past its deadline\n",
          past_deadline);
      // The bracket ends here; a later one's shorter runs may still fit, unless this rung
      // could start none at all.
      bracket_cut_ = true;
      if (requests.empty()) result_.stopped_at_deadline = true;
    }
    std::vector<RunRecord> done;
    for (std::size_t i = 0; i < jobs.size(); ++i) {
      if (!settled[i]) {
        if (!not_started[i]) result_.stopped_at_deadline = true;
      } else {
        done.push_back(std::move(jobs[i]));
      }
    }
    return done;
  }

  // A run an earlier session finished: its outcome, if it is the same configuration.
  absl::Status replay(const RunRecord& earlier, RunRecord& r) const {
    if (!sameVector(earlier.vector, r.vector)) {
      return absl::FailedPreconditionError(
          absl::StrCat(runs_path_, ": run ", runKey(r.config_id, r.budget),
                       " has another configuration than this study's replay"));
    }
    r.loss = earlier.loss, r.failed = earlier.failed, r.error = earlier.error;
    r.seconds = earlier.seconds, r.metrics = earlier.metrics;
    r.lost_attempts = earlier.lost_attempts;
    r.resumed = true;
    return absl::OkStatus();
  }

  // A run's result in its record, with a progress line (the time, the loss, the ETA).
  void record(RunRecord& r, RunResult result) {
    r.loss = result.loss, r.failed = result.failed, r.error = std::move(result.error);
    r.metrics = std::move(result.metrics), r.seconds = result.seconds;
    r.lost_attempts = std::move(result.lost_attempts);
    epochs_run_ += r.budget, rung_epochs_ += r.budget, seconds_run_ += r.seconds;
    progress_ << absl::StrFormat(
        "  [%s] it %d rung %d config %s budget %.3g: %s (%.1f s)%s\n",
        absl::FormatTime("%H:%M:%S", absl::Now(), absl::LocalTimeZone()), r.iteration, r.rung,
        r.config_id, r.budget,
        r.failed ? "FAILED: " + r.error : absl::StrFormat("loss %.4f", r.loss), r.seconds, eta());
    progress_.flush();
  }

  // The schedule's remaining epochs at the rate of the runs evaluated in this session, or the
  // time to the deadline when that comes first (a fit's schedule is far longer than its budget).
  std::string eta() const {
    const auto now = std::chrono::steady_clock::now();
    const double spent = std::chrono::duration<double>(now - started_).count();
    const double left = schedule_epochs_ - result_.total_epochs - rung_epochs_;
    if (epochs_run_ <= 0 || schedule_epochs_ <= 0 || left <= 0) return "";
    const double schedule_s = left * spent / epochs_run_;
    if (o_.deadline) {
      const double deadline_s = std::chrono::duration<double>(*o_.deadline - now).count();
      if (deadline_s < schedule_s) {
        return absl::StrFormat(
            ", study ends at its deadline in %s",
            absl::FormatDuration(absl::Seconds(std::round(std::max(0.0, deadline_s)))));
      }
    }
    return absl::StrFormat(", study ETA %s",
                           absl::FormatDuration(absl::Seconds(std::round(schedule_s))));
  }

  // Records a rung's results in job order: the model and the anytime curve see them
  // identically whatever the finishing order was.
  void absorb(const std::vector<RunRecord>& done) {
    for (const auto& r : done) {
      sampler_.observe(r.vector, r.budget, r.loss, rng_);
      result_.total_epochs += r.budget;
      if (r.resumed) ++result_.resumed_runs;
      result_.runs.push_back(r);
      result_.runs.back().job = static_cast<int>(result_.runs.size()) - 1;
      if (std::abs(r.budget - o_.max_budget) < 1e-9 && !r.failed && r.loss < best_max_) {
        best_max_ = r.loss;
        result_.incumbent = static_cast<int>(result_.runs.size()) - 1;
      }
      result_.best_loss_vs_epochs.emplace_back(result_.total_epochs, best_max_);
    }
  }

  const SearchSpace& space_;
  const StudyOptions& o_;
  std::ostream& progress_;
  const std::map<std::string, RunRecord> finished_;
  const std::string runs_path_;
  std::mt19937_64 rng_;
  BohbSampler sampler_;
  RunLog log_;
  std::unique_ptr<RunExecutor> own_executor_;
  RunExecutor* executor_;
  const std::chrono::steady_clock::time_point started_ = std::chrono::steady_clock::now();
  double schedule_epochs_ = 0;  // the whole schedule's budget, for the ETA
  double rung_epochs_ = 0;      // of runs recorded in the rung under way
  double epochs_run_ = 0;       // of runs evaluated in this session
  double seconds_run_ = 0;      // their evaluation time, summed over the workers
  bool bracket_cut_ = false;    // a run of the bracket under way would end past the deadline
  StudyResult result_;
  double best_max_ = INFINITY;
};

}  // namespace

absl::StatusOr<StudyResult> runStudy(const SearchSpace& space, const StudyOptions& o,
                                     const Objective& objective, std::ostream& progress) {
  if (auto s = space.validate(); !s.ok()) return s;
  if (o.iterations < 1) return absl::InvalidArgumentError("iterations must be >= 1");
  if (o.workers < 1) return absl::InvalidArgumentError("workers must be >= 1");
  if (o.out_dir.empty()) return absl::InvalidArgumentError("the study needs an output folder");
  auto brackets = hyperbandBrackets(o.min_budget, o.max_budget, o.eta);
  if (!brackets.ok()) return brackets.status();
  if (auto s = claimFolder(space, o); !s.ok()) return s;
  const auto runs_path = (fs::path(o.out_dir) / kRunsFile).string();
  auto finished = finishedRuns(runs_path, progress);
  if (!finished.ok()) return finished.status();
  if (!finished->empty()) {
    progress << absl::StrFormat("resuming the study in %s: %d finished runs found\n", o.out_dir,
                                finished->size());
  }
  const auto start = std::chrono::steady_clock::now();
  StudyRunner runner(space, o, objective, progress, std::move(*finished), runs_path);
  if (auto s = runner.openLog(); !s.ok()) return s;
  if (auto s = o.method == Method::kRandom ? runner.runRandom(*brackets)
                                           : runner.runHyperband(*brackets);
      !s.ok()) {
    return s;
  }
  StudyResult& result = runner.result();
  if (result.stopped_at_deadline) progress << "study stopped at its deadline\n";
  progress << absl::StrFormat(
      "study done: %d runs (%d resumed), %.0f epochs, %.0f s; best loss at budget %.3g: %s\n",
      result.runs.size(), result.resumed_runs, result.total_epochs,
      std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count(), o.max_budget,
      result.incumbent >= 0
          ? absl::StrFormat("%.4f (config %s)", result.runs[result.incumbent].loss,
                            result.runs[result.incumbent].config_id)
          : "none");
  return std::move(result);
}

}  // namespace regolith::tuning
