#pragma once
// Where a study's runs are evaluated: threads in this process (the default), or worker ranks of
// an MPI job (cluster/, `mpirun regolith tune`). The study hands over one rung at a time and
// absorbs the results in job order once the rung is complete, so its outcome does not depend on
// the executor, the number of workers or the order in which runs finish.

#include <cstddef>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/tuning/SearchSpace.h"

namespace regolith::tuning {

struct RunContext {
  std::string config_id;  // "<iteration>-<index>" as HpBandSter's (iteration, 0, index)
  double budget = 0;
  std::uint64_t seed = 0;  // derived from the study seed and the config id
  bool max_budget = false;
};

struct RunOutcome {
  double loss = 0;  // lower is better; NaN / inf count as failed
  nlohmann::json metrics = nlohmann::json::object();
};

// Returning an error (or throwing) records a failed run with loss +inf; the study goes on.
using Objective = std::function<absl::StatusOr<RunOutcome>(const Config&, const RunContext&)>;

struct RunRequest {
  Config config;
  RunContext context;
};

struct RunResult {
  double loss = 0;  // +inf when failed
  bool failed = false;
  std::string error;
  nlohmann::json metrics = nlohmann::json::object();
  double seconds = 0;  // the objective's wall time where it ran
  // Attempts lost before this one (a worker that died or overran its time), as
  // {"worker": "rank 2", "reason": "..."}; empty when the first attempt finished.
  nlohmann::json lost_attempts = nlohmann::json::array();
};

// Calls the objective and times it: an error, an exception or a non-finite loss is a failed run.
RunResult evaluateRun(const Objective& objective, const RunRequest& request);

class RunExecutor {
 public:
  virtual ~RunExecutor() = default;
  // Evaluates the requests. `finished(i, result)` is called once per evaluated request as it
  // ends, in any order, never two calls at once. A request is only started while `may_start()`
  // says yes (a study's deadline); the others are never passed to `finished`. Several studies
  // may share one executor from their own threads. An error means the executor itself failed
  // (no worker left), not that a run did.
  using Finished = std::function<void(std::size_t, RunResult)>;
  using MayStart = std::function<bool()>;
  virtual absl::Status evaluate(const std::vector<RunRequest>& requests, const Finished& finished,
                                const MayStart& may_start) = 0;
};

// `threads` threads of this process, each calling `objective`.
std::unique_ptr<RunExecutor> threadExecutor(Objective objective, int threads);

// The wire form of requests and results, for executors that ship them to other processes.
nlohmann::json runRequestJson(const RunRequest& request);
absl::StatusOr<RunRequest> runRequestFromJson(const nlohmann::json& j);
nlohmann::json runResultJson(const RunResult& result);
absl::StatusOr<RunResult> runResultFromJson(const nlohmann::json& j);

}  // namespace regolith::tuning
