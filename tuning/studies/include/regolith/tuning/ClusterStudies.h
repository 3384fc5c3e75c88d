#pragma once
// `regolith tune` (one study or a grid) and `train --cross-validate` over the ranks of an MPI
// job: rank 0 runs the same Study code and rung barriers as one process does (so the outcome
// does not depend on the number of ranks) and writes runs.jsonl, the single record; ranks
// 1..N-1 evaluate runs and folds. Every rank is started with the same command line, so each
// builds the same list of studies and the tasks name a study by its index.
//
//   mpirun --enable-recovery -np 4 regolith tune --data D --out O   # 1 scheduler, 3 workers

#include <memory>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Training.h"
#include "regolith/cluster/Message.h"
#include "regolith/cluster/MpiJob.h"
#include "regolith/cluster/WorkPool.h"
#include "regolith/tuning/RunExecutor.h"
#include "regolith/tuning/TrainingStudy.h"

namespace regolith::tuning {

struct ClusterOptions {
  // Where workers get their windows: each reads the dataset from its own path (a shared file
  // system), or rank 0 sends the prepared windows (--mpi-data send).
  bool send_data = false;
  // Where max-budget bundles and fold bundles go: written by the worker into the (shared)
  // study folder, or sent back for rank 0 to write (--mpi-bundles send).
  bool send_bundles = false;
  cluster::PoolOptions pool;
};

// Rank 0's side.
class StudyCluster {
 public:
  StudyCluster(cluster::MpiJob& job, ClusterOptions options, std::ostream& progress);
  ~StudyCluster();

  // An executor that runs study `index`'s runs on the workers; `data` is its loaded data (sent
  // to workers that ask for it, with --mpi-data send).
  std::unique_ptr<RunExecutor> executorFor(int index, const TrainingStudyJob& study,
                                           std::shared_ptr<const classifier::TrainingData> data);
  // The folds of `job` on the workers; the same summary and cv.json as one process writes.
  absl::StatusOr<classifier::CrossValidation> crossValidate(const classifier::TrainingJob& job,
                                                            std::ostream& progress);
  int workers() const;

  class Impl;  // ClusterStudies.cpp: the pool and the data workers may ask for

 private:
  std::unique_ptr<Impl> impl_;
};

// A worker rank's side: evaluates the runs of `studies` and the folds of `cross_validation`
// that rank 0 sends, until it says stop.
struct WorkerJobs {
  std::vector<TrainingStudyJob> studies;
  std::optional<classifier::TrainingJob> cross_validation;
};
absl::Status serveStudies(cluster::MpiJob& job, const WorkerJobs& jobs,
                          const ClusterOptions& options);

// Prepared windows as a message and back (--mpi-data send): parts, normalizer, channels,
// classes, clock and idle rule; the recordings themselves stay on rank 0.
cluster::Message trainingDataMessage(const classifier::TrainingData& d);
absl::StatusOr<classifier::TrainingData> trainingDataFromMessage(const cluster::Message& m);

}  // namespace regolith::tuning
