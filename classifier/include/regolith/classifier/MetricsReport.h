#pragma once
// Metrics as a person reads them (a few aligned lines) and as JSON (eval --json, cv.json,
// a study's runs.jsonl).

#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/Metrics.h"
#include "regolith/classifier/Training.h"

namespace regolith::classifier {

// Per-class figures keyed by class name; NaN (an empty TP/TN/FP/FN group, an AUROC with no
// errors to rank) becomes null.
nlohmann::json metricsJson(const ClassificationMetrics& m, const std::vector<std::string>& classes);
// The inverse (an MPI worker's fold metrics back on rank 0); InvalidArgument naming the key.
absl::StatusOr<ClassificationMetrics> metricsFromJson(const nlohmann::json& j,
                                                      const std::vector<std::string>& classes);
void printMetrics(std::ostream& out, const ClassificationMetrics& m,
                  const std::vector<std::string>& classes);
// An AUROC(uncertainty -> error) as printed: "0.912", or "n/a (no errors to rank)" for NaN.
std::string aurocText(double auroc);

// A line or two on how well the uncertainties flag unseen terrain.
void printUnseen(std::ostream& out, const UnseenTerrain& unseen);
// "novelty flag: X % of known-terrain windows (false alarms)" (EvalResult::known_flagged_share).
void printKnownFlagged(std::ostream& out, double share);

// The warning for a temperature fit that ended at kMinTemperature
// (TrainReport::temperature_at_lower_bound), with what to do about it.
void printTemperatureAtBound(std::ostream& out);
// The note for an eval whose bundle predates the validation statistic's quantiles
// (EvalResult::novelty_quantiles_recomputed_from, > 0: that many validation windows).
void printNoveltyQuantilesRecomputed(std::ostream& out, int validation_windows);
// The note for an eval of a part the network trained on (EvalResult::part_trained_on).
void printPartTrainedOn(std::ostream& out, SplitPart part);
// "augmentation offsets (measured, normalised units): ch 0.12, ..." (TrainReport::
// augment_offset_spread, one per channel name), and the members' scales where they have their
// own (TrainOptions::member_offset_scales); nothing when `spread` is empty.
void printOffsetSpread(std::ostream& out, const std::vector<std::string>& channels,
                       const std::vector<double>& spread,
                       const std::vector<double>& member_scales = {});
nlohmann::json unseenJson(const UnseenTerrain& unseen);
// The inverse (an MPI worker's fold); InvalidArgument naming the key.
absl::StatusOr<UnseenTerrain> unseenFromJson(const nlohmann::json& j);
// Per-window outcomes as rows [confidence, true_probability, predictive_entropy,
// mutual_information, correct 0/1] (an MPI worker's fold, for the out-of-fold figures), and the
// inverse; InvalidArgument naming the row.
nlohmann::json outcomesJson(const std::vector<WindowOutcome>& outcomes);
absl::StatusOr<std::vector<WindowOutcome>> outcomesFromJson(const nlohmann::json& j);
// The keys of cv.json: <figure>_mean / <figure>_std, and per_fold (each fold's metrics, its
// model's class_names and, when it left classes out, unseen_terrain), and out_of_fold (the
// pooled figures, PooledMetrics) when the folds kept their outcomes.
nlohmann::json crossValidationJson(const CrossValidation& cv);

}  // namespace regolith::classifier
