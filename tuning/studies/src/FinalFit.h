#pragma once
// `regolith fit`'s steps 3 and 4 (Fit.h): the chosen configuration retrained for the final
// network, scored on the test part, saved.

#include <cmath>
#include <cstdint>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Training.h"
#include "regolith/tuning/Fit.h"

namespace regolith::tuning {

// One configuration trained on the training part and measured on the validation part.
struct Candidate {
  classifier::ModelSpec spec;
  classifier::TrainOptions training;
  double validation_loss = INFINITY;  // the best epoch's
  int best_epoch = 1;
  std::vector<int> member_best_epochs;      // an ensemble's, per member
  double temperature = 1;                   // fitted on validation
  bool temperature_at_lower_bound = false;  // TrainReport's
  // Its view of the validation part, for the novelty model (runs that may be chosen only).
  classifier::WindowsSeen validation_seen;
  double seconds = 0;
};

// Step 3's parts: what the final network trains on, and what calibrates it (none: it takes its
// run's temperature and novelty threshold).
struct FinalParts {
  classifier::WindowBatch train, calibration;
};

// Training + validation; with FitJob::hold_out_calibration, training + the validation rows
// finalFitRows deals to training, and the rest to calibrate.
FinalParts finalParts(const classifier::PreparedData& parts, bool hold_out_calibration);

// Steps 3 and 4: the choice retrained on the final parts for its run's best epochs at its run's
// learning rates, with its run's temperature and novelty threshold or ones fitted on the
// calibration windows, scored on the test part, saved.
absl::StatusOr<FitResult> retrainAndSave(const FitJob& c, const classifier::TrainingData& l,
                                         const FinalParts& final_parts, const Candidate& chosen,
                                         bool chose_defaults, int study_runs);

}  // namespace regolith::tuning
