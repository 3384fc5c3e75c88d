#pragma once
// This process as one rank of an MPI job (`mpirun -np N regolith ...`, or `srun` under Slurm):
// a thin RAII layer over Open MPI's C API, the only file that includes <mpi.h>. Rank 0 runs
// the scheduler (WorkPool.h), ranks 1..N-1 evaluate what it sends (Worker.h).
//
// Built without MPI (cmake -DREGOLITH_MPI=OFF, or no libopenmpi-dev), `mpiAvailable()` is
// false and `join` says so; everything else runs as one process.

#include <memory>
#include <optional>
#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace regolith::cluster {

// Message kinds (MPI tags).
enum class Tag : int {
  kTask = 1,       // rank 0 -> worker: evaluate this
  kData = 2,       // rank 0 -> worker: the data a task needs (prepared windows)
  kStop = 3,       // rank 0 -> worker: no more work; finalize
  kQuit = 4,       // rank 0 -> worker: you were given up on, your task requeued; exit now
  kHeartbeat = 5,  // both ways: alive (every few seconds, busy or idle)
  kResult = 6,     // worker -> rank 0: a task's result
  kNeedData = 7,   // worker -> rank 0: send the data this task names
};

// Whether this binary was built with MPI.
bool mpiAvailable();
// Whether the process was started as a rank of an MPI job (mpirun's or PMI's environment).
bool launchedUnderMpi();

struct Incoming {
  int source = 0;
  Tag tag = Tag::kHeartbeat;
  std::size_t bytes = 0;
};

class MpiJob {
 public:
  // MPI_Init_thread (serialised threads: rank 0's dispatcher thread makes every call after
  // init). FailedPrecondition when built without MPI or MPI cannot start.
  static absl::StatusOr<std::unique_ptr<MpiJob>> join(int* argc, char*** argv);
  ~MpiJob();  // end(0) unless end() was called
  MpiJob(const MpiJob&) = delete;
  MpiJob& operator=(const MpiJob&) = delete;

  // After a rank was lost, MPI_Finalize may wait for it for ever (a send to it that never
  // completes, a fence it never joins): the job then ends with MPI_Abort instead.
  void endByAbort() { abort_at_end_ = true; }
  // Leaves the job with this process's exit code: MPI_Finalize, or after endByAbort(),
  // MPI_Abort(exit_code), once the results are written. (Under --enable-recovery, Open MPI's
  // mpirun exits 0 whatever its ranks did.)
  void end(int exit_code);

  int rank() const { return rank_; }
  int size() const { return size_; }
  std::string host() const { return host_; }

  // A send that returns at once; the bytes stay alive in the handle until `sent` says done
  // (a send to a dead rank may never complete: drop the handle without waiting).
  struct Send;
  std::shared_ptr<Send> sendAsync(int to, Tag tag, std::shared_ptr<const std::string> bytes);
  static bool sent(Send& s);
  // A send that waits until the message is delivered, at most `timeout_s` (a dead peer would
  // block a plain MPI_Send for ever): Unavailable then.
  absl::Status send(int to, Tag tag, const std::string& bytes, double timeout_s);
  // The next waiting message from `from` (any rank when -1), without receiving it.
  std::optional<Incoming> poll(int from = -1);
  // Receives the message `poll` announced.
  std::string receive(const Incoming& m);

 private:
  MpiJob() = default;
  int rank_ = 0, size_ = 1;
  bool abort_at_end_ = false, ended_ = false;
  std::string host_;
};

}  // namespace regolith::cluster
