#include "regolith/cluster/MpiJob.h"

#include <mpi.h>

#include <chrono>
#include <cstdio>
#include <cstdlib>
#include <iostream>
#include <limits>
#include <thread>

#include "absl/strings/str_cat.h"

namespace regolith::cluster {

struct MpiJob::Send {
  std::shared_ptr<const std::string> bytes;
  MPI_Request request = MPI_REQUEST_NULL;
  bool done = false;
};

bool mpiAvailable() { return true; }

bool launchedUnderMpi() {
  for (const char* v : {"OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"}) {
    if (std::getenv(v) != nullptr) return true;
  }
  return false;
}

absl::StatusOr<std::unique_ptr<MpiJob>> MpiJob::join(int* argc, char*** argv) {
  int provided = 0;
  if (MPI_Init_thread(argc, argv, MPI_THREAD_SERIALIZED, &provided) != MPI_SUCCESS) {
    return absl::FailedPreconditionError("MPI_Init_thread failed");
  }
  if (provided < MPI_THREAD_SERIALIZED) {
    MPI_Finalize();
    return absl::FailedPreconditionError(
        "this MPI library cannot give serialised threads (MPI_THREAD_SERIALIZED)");
  }
  // A failed peer must not abort this rank: rank 0 notices lost workers and requeues their work.
  MPI_Comm_set_errhandler(MPI_COMM_WORLD, MPI_ERRORS_RETURN);
  std::unique_ptr<MpiJob> job(new MpiJob());
  MPI_Comm_rank(MPI_COMM_WORLD, &job->rank_);
  MPI_Comm_size(MPI_COMM_WORLD, &job->size_);
  char name[MPI_MAX_PROCESSOR_NAME];
  int length = 0;
  MPI_Get_processor_name(name, &length);
  job->host_.assign(name, static_cast<std::size_t>(length));
  return job;
}

MpiJob::~MpiJob() { end(0); }

void MpiJob::end(int exit_code) {
  if (ended_) return;
  ended_ = true;
  if (abort_at_end_) {
    std::cerr << "regolith: rank 0: workers were lost, so the job ends with MPI_Abort(" << exit_code
              << ") rather than wait for them in MPI_Finalize; its results are "
              << (exit_code == 0 ? "complete" : "as reported above") << "\n";
    std::cout.flush();
    std::fflush(nullptr);
    MPI_Abort(MPI_COMM_WORLD, exit_code);
  }
  MPI_Finalize();
}

std::shared_ptr<MpiJob::Send> MpiJob::sendAsync(int to, Tag tag,
                                                std::shared_ptr<const std::string> bytes) {
  auto s = std::make_shared<Send>();
  s->bytes = std::move(bytes);
  if (MPI_Isend(s->bytes->data(), static_cast<int>(s->bytes->size()), MPI_BYTE, to,
                static_cast<int>(tag), MPI_COMM_WORLD, &s->request) != MPI_SUCCESS) {
    s->done = true;  // the peer is gone: nothing will arrive
  }
  return s;
}

bool MpiJob::sent(Send& s) {
  if (s.done) return true;
  int flag = 0;
  if (MPI_Test(&s.request, &flag, MPI_STATUS_IGNORE) != MPI_SUCCESS) flag = 1;
  s.done = flag != 0;
  return s.done;
}

absl::Status MpiJob::send(int to, Tag tag, const std::string& bytes, double timeout_s) {
  if (bytes.size() > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
    return absl::ResourceExhaustedError(
        absl::StrCat("a ", bytes.size(), "-byte message is over MPI's 2 GiB per message"));
  }
  auto s = sendAsync(to, tag, std::make_shared<const std::string>(bytes));
  const auto t0 = std::chrono::steady_clock::now();
  while (!sent(*s)) {
    if (std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count() > timeout_s) {
      // MPI may still read the buffer: it stays allocated (the rank is about to give up).
      new std::shared_ptr<Send>(std::move(s));
      return absl::UnavailableError(
          absl::StrCat("rank ", to, " took no message for ", timeout_s, " s"));
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(1));
  }
  return absl::OkStatus();
}

std::optional<Incoming> MpiJob::poll(int from) {
  int flag = 0;
  MPI_Status status;
  if (MPI_Iprobe(from < 0 ? MPI_ANY_SOURCE : from, MPI_ANY_TAG, MPI_COMM_WORLD, &flag, &status) !=
          MPI_SUCCESS ||
      !flag) {
    return std::nullopt;
  }
  int count = 0;
  MPI_Get_count(&status, MPI_BYTE, &count);
  return Incoming{status.MPI_SOURCE, static_cast<Tag>(status.MPI_TAG),
                  static_cast<std::size_t>(count)};
}

std::string MpiJob::receive(const Incoming& m) {
  std::string bytes(m.bytes, '\0');
  MPI_Recv(bytes.data(), static_cast<int>(bytes.size()), MPI_BYTE, m.source,
           static_cast<int>(m.tag), MPI_COMM_WORLD, MPI_STATUS_IGNORE);
  return bytes;
}

}  // namespace regolith::cluster
