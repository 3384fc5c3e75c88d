#pragma once
// `regolith tune` and `train --cross-validate` as ranks of an MPI job: the flags they share
// (--mpi-data, --mpi-bundles, the worker timeouts) and the runs on either side.

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/cluster/MpiJob.h"
#include "regolith/tuning/ClusterStudies.h"

namespace regolith::clients {

struct ClusterFlags {
  std::string data = "read";       // read | send
  std::string bundles = "shared";  // shared | send
  std::string heartbeat_timeout = "60s";
  std::string run_timeout = "0";  // 0: none
  std::string status_every = "30s";
};

void addClusterFlags(CLI::App* app, ClusterFlags& flags);
absl::StatusOr<tuning::ClusterOptions> clusterOptions(const ClusterFlags& flags);

// Rank 0 runs the studies (one, or a grid) with the workers; the other ranks serve. Returns
// the exit code; `summary` is rank 0's result for --json (a study's summary, or the grid's
// finished study names).
int runStudiesOnCluster(cluster::MpiJob& job, const ClusterFlags& flags,
                        const std::vector<tuning::TrainingStudyJob>& studies, bool grid,
                        nlohmann::json& summary);
int crossValidateOnCluster(cluster::MpiJob& job, const ClusterFlags& flags,
                           const classifier::TrainingJob& train, nlohmann::json& summary);

}  // namespace regolith::clients
