#pragma once
// What `regolith fit` may choose (Fit.cpp): the space its search samples, and how long a study
// run takes to retrain (runToRetrain in Fit.h picks by it).

#include "absl/status/statusor.h"
#include "regolith/tuning/Fit.h"
#include "regolith/tuning/SearchSpace.h"
#include "regolith/tuning/Study.h"

namespace regolith::tuning {

// The paper's cnn space plus the head, the dropout placement, the front ends that fit the
// job's window, and the measured level offsets (kLevelOffsetChoices).
absl::StatusOr<SearchSpace> fitSpace(const FitJob& job);

// How long retraining run `r` for the final fit takes at its pace in the study [s]: seconds per
// epoch times its best epoch (its members' mean) times `parts` (the final fit's training windows
// over the training part's).
double retrainSeconds(const RunRecord& r, double parts);

}  // namespace regolith::tuning
