#pragma once
// Rank 0's side of an MPI job: hands tasks to the worker ranks and collects their results.
//
// One dispatcher thread makes every MPI call. A worker sends a heartbeat every few seconds;
// one silent for `heartbeat_timeout_s` (it died, or its node did) or busy on one task for
// longer than `task_timeout_s` (it hangs; it is told to exit) is lost: its task goes back to
// the front of the queue, to the next free rank, and the lost attempt is reported with the
// result. The pool fails only when every worker is lost.
//
// Data a task needs (a study's prepared windows) is named by a key; the first time a worker
// needs a key it asks, and the pool sends what `DataProvider` makes of it (made once, kept
// for the next worker).

#include <functional>
#include <memory>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/cluster/Message.h"
#include "regolith/cluster/MpiJob.h"

namespace regolith::cluster {

struct Task {
  Message message;       // what the worker's handler receives
  std::string data_key;  // data the handler needs with it, or empty
  std::string label;     // for progress lines: "study 3 run 2-0 budget 9"
};

struct TaskResult {
  absl::StatusOr<Message> message;  // the handler's result, or its error
  int rank = 0;                     // the worker that finished it
  // Attempts lost before this one: [{"rank": 2, "host": "node3", "reason": "..."}].
  nlohmann::json lost_attempts = nlohmann::json::array();
};

struct PoolOptions {
  double heartbeat_timeout_s = 60;  // silence after which a worker is lost
  double task_timeout_s = 0;        // longest one task may take; 0: no limit
  double status_every_s = 30;       // one line per rank on `progress` this often
};

using DataProvider = std::function<absl::StatusOr<Message>(const std::string& key)>;

class WorkPool {
 public:
  // `job` must be rank 0 of at least two ranks, and outlive the pool.
  WorkPool(MpiJob& job, PoolOptions options, DataProvider data, std::ostream& progress);
  ~WorkPool();  // tells the live workers to stop, then ends the dispatcher
  WorkPool(const WorkPool&) = delete;
  WorkPool& operator=(const WorkPool&) = delete;

  using Done = std::function<void(std::size_t, TaskResult)>;
  // Runs the tasks (a task starts only while `may_start()` is true; null: always). `done` is
  // called on the dispatcher thread, once per started task, never two at once across all runs.
  // Callable from several threads at once. Unavailable when every worker is lost.
  absl::Status run(std::vector<Task> tasks, const Done& done,
                   const std::function<bool()>& may_start = nullptr);

  int workers() const;  // worker ranks not lost

 private:
  class Dispatcher;
  std::unique_ptr<Dispatcher> dispatcher_;
};

}  // namespace regolith::cluster
