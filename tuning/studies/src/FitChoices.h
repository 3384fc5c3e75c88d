#pragma once
// What `regolith fit` may choose (Fit.cpp): the space its search samples, and how long a study
// run takes to retrain (runToRetrain in Fit.h picks by it).

#include <vector>

#include "absl/status/statusor.h"
#include "regolith/tuning/Fit.h"
#include "regolith/tuning/SearchSpace.h"
#include "regolith/tuning/Study.h"

namespace regolith::tuning {

// The paper's cnn space plus the head, the dropout placement, the front ends that fit the
// job's window, and the measured level offsets (kLevelOffsetChoices).
absl::StatusOr<SearchSpace> fitSpace(const FitJob& job);

// The epochs a retraining runs for: an ensemble's members' mean best epoch, else `best_epoch`.
double meanBestEpoch(double best_epoch, const std::vector<int>& member_best_epochs);

// How long a retraining takes at its run's pace [s]: the run's seconds per epoch times
// `best_epochs` times `parts` (the final fit's training windows over the training part's).
double retrainSeconds(double run_seconds, double run_epochs, double best_epochs, double parts);
// The same for a study run, from its budget and recorded best epochs.
double retrainSeconds(const RunRecord& r, double parts);

}  // namespace regolith::tuning
