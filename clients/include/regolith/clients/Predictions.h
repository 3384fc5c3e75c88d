#pragma once
// `regolith eval --predictions FILE`: one row per window of the part evaluated, so users compute
// their own metrics. Columns: recording, start_ns, end_ns (the window's span in the log's clock),
// label and predicted (class names), p_<class> for every class (mean over the passes),
// predictive_entropy_nats, expected_entropy_nats, mutual_information_nats; for bundles with a
// novelty model novelty_score and `novel` (score above 1), and each signal's own score
// (terrain_density_nll, feature_density_nll, waveform_residual). With the result's vectors (--prediction-vectors)
// also feature_<i> (the network's features) and signature_<channel>_<statistic> (Novelty.h).
// FILE ending in .csv: CSV with a header (RFC 4180 quoting, by libcsv); otherwise JSON Lines,
// one object per window with the same keys.

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "regolith/classifier/Evaluation.h"

namespace regolith::clients {

// PermissionDenied naming the file when it cannot be written (also at close: a full disk).
absl::Status writePredictions(const std::string& path, const classifier::EvalResult& result);
// A cross-validation's folds, results[k] being fold k's: every row starts with `fold` (k). A
// fold model that lacks a class (a recording split that held out its only recording) has no
// p_<class> for it: JSON Lines leave the key out, CSV leaves the field empty under a header that
// merges every fold's columns.
absl::Status writeFoldPredictions(const std::string& path,
                                  const std::vector<const classifier::EvalResult*>& results);

}  // namespace regolith::clients
