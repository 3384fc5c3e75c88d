// MpiJob for a build without MPI: nothing can join a job, so nothing else here is reached.
#include "regolith/cluster/MpiJob.h"

namespace regolith::cluster {

struct MpiJob::Send {};

bool mpiAvailable() { return false; }
bool launchedUnderMpi() { return false; }

absl::StatusOr<std::unique_ptr<MpiJob>> MpiJob::join(int*, char***) {
  return absl::FailedPreconditionError(
      "this regolith was built without MPI (install libopenmpi-dev and rebuild)");
}

MpiJob::~MpiJob() = default;
void MpiJob::end(int) {}
std::shared_ptr<MpiJob::Send> MpiJob::sendAsync(int, Tag, std::shared_ptr<const std::string>) {
  return std::make_shared<Send>();
}
bool MpiJob::sent(Send&) { return true; }
absl::Status MpiJob::send(int, Tag, const std::string&, double) {
  return absl::FailedPreconditionError("built without MPI");
}
std::optional<Incoming> MpiJob::poll(int) { return std::nullopt; }
std::string MpiJob::receive(const Incoming&) { return {}; }

}  // namespace regolith::cluster
