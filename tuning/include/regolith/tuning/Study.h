#pragma once
// A hyperparameter study: BOHB, plain Hyperband (same brackets, uniform sampling) or random
// search (random configurations at the maximum budget, as many as fit in the same total
// epochs), over a SearchSpace and an objective that trains at a budget and returns a loss.
//
// Every finished run is appended to <out>/runs.jsonl (one JSON object per line, flushed and
// fsync'd) the moment it finishes; rerunning the same study replays the schedule and reuses the
// recorded runs instead of redoing them. Runs of one rung go to `workers` threads; their
// results are applied to the model in job order once the rung is complete, and a bracket's first
// rung is sampled when the bracket starts, so the study does not depend on which parallel run
// finishes first. (HpBandSter samples each configuration when a worker frees up and may start
// the next bracket before the last rung ends; here a rung is a barrier.)

#include <chrono>
#include <cstdint>
#include <functional>
#include <nlohmann/json.hpp>
#include <optional>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/tuning/Bohb.h"
#include "regolith/tuning/Hyperband.h"
#include "regolith/tuning/RunExecutor.h"
#include "regolith/tuning/SearchSpace.h"

namespace regolith::tuning {

enum class Method { kBohb, kHyperband, kRandom };
absl::StatusOr<Method> methodFromName(const std::string& name);
const char* methodName(Method m);

struct StudyOptions {
  Method method = Method::kBohb;
  double min_budget = 1, max_budget = 50, eta = 3;
  int iterations = 20;
  int workers = 1;
  std::uint64_t seed = 1;
  std::string out_dir;
  BohbOptions bohb;
  // A wall-clock end (regolith fit): no run starts after it, nor one that this session's pace
  // (the configuration's at an earlier rung, or else every timed run's, per epoch) says would
  // end past it. Such a run ends its bracket, and the next bracket's shorter runs may still
  // fit; the study ends at the deadline, or at a rung that can start no run, with the runs
  // finished by then (a run under way completes). Unset: the schedule runs to its end.
  std::optional<std::chrono::steady_clock::time_point> deadline;
  // Evaluates the runs (not owned); null: `workers` threads of this process.
  RunExecutor* executor = nullptr;
};

struct RunRecord {
  int job = 0;  // position in the schedule
  int iteration = 0, rung = 0;
  std::string config_id;
  Vector vector;
  Config config;
  double budget = 0, loss = 0, seconds = 0;
  bool failed = false, model_based = false, resumed = false;
  std::string error;
  nlohmann::json metrics;
  nlohmann::json lost_attempts = nlohmann::json::array();  // RunResult::lost_attempts
};

struct StudyResult {
  std::vector<RunRecord> runs;
  int resumed_runs = 0;
  double total_epochs = 0;  // sum of the budgets of every run, resumed included
  int incumbent = -1;       // index in runs of the best run at the maximum budget
  // Best loss at the maximum budget so far, after each run in schedule order, with the epochs
  // spent up to it: the anytime curve for comparing methods.
  std::vector<std::pair<double, double>> best_loss_vs_epochs;
  bool stopped_at_deadline = false;  // StudyOptions::deadline ended it before its schedule
};

// InvalidArgument for bad options or space; FailedPrecondition when <out>/runs.jsonl belongs to
// another study (different options, seed or space) or is corrupt, naming the line.
absl::StatusOr<StudyResult> runStudy(const SearchSpace& space, const StudyOptions& options,
                                     const Objective& objective, std::ostream& progress);

nlohmann::json runJson(const RunRecord& r);

}  // namespace regolith::tuning
