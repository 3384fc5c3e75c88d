#pragma once
// The objective of a training study (TrainingStudy.cpp), shared with the MPI worker ranks
// (ClusterStudies.cpp) so that a run trains the same wherever it runs.

#include <string>

#include "regolith/classifier/Training.h"
#include "regolith/tuning/RunExecutor.h"
#include "regolith/tuning/TrainingStudy.h"

namespace regolith::tuning {

// Trains the sampled configuration for the run's budget; loss = the best validation
// cross-entropy (the test part is scored for the report, never for the loss). Max-budget runs
// save their bundle in <bundles_dir>/<config id>. `job` and `d` must outlive the objective.
Objective trainingObjective(const TrainingStudyJob& job, const classifier::TrainingData& d,
                            const std::string& bundles_dir);

}  // namespace regolith::tuning
