#pragma once
// A worker rank's side of an MPI job (ranks 1..N-1): receives tasks from rank 0, runs the
// handler on a thread of its own while the main thread keeps sending heartbeats, and sends the
// result back. Returns when rank 0 says stop. When rank 0 falls silent or stops taking messages
// (it died: under --enable-recovery nothing else would end this rank) the process exits, with
// a line on stderr: MPI_Finalize would wait for the dead rank.

#include <functional>

#include "absl/status/statusor.h"
#include "regolith/cluster/Message.h"
#include "regolith/cluster/MpiJob.h"

namespace regolith::cluster {

// `data` is the message the task's data key names (null when it names none). An error goes
// back to rank 0 as the task's result.
using TaskHandler =
    std::function<absl::StatusOr<Message>(const Message& task, const Message* data)>;

struct WorkerOptions {
  double heartbeat_every_s = 2;
  double rank0_timeout_s = 60;  // rank 0 silent this long: give up
  int data_slots = 4;           // data messages kept (a grid's studies each have their own windows)
};

absl::Status serveTasks(MpiJob& job, const TaskHandler& handler, WorkerOptions options = {});

}  // namespace regolith::cluster
