#pragma once
// The classes a split leaves without training windows, scored as unseen terrain by the model
// trained without them (Training.h: leaveOutUntrainedClasses).

#include "absl/status/statusor.h"
#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/Training.h"

namespace regolith::classifier {

// The left-out classes' test windows (data.unseen_test) ranked against the known test windows by
// the bundle's entropy, MI and novelty score.
absl::StatusOr<UnseenTerrain> scoreLeftOut(const ModelBundle& bundle, const TrainingData& data);

}  // namespace regolith::classifier
