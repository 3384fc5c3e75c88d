#pragma once
// Candidate selection over finished studies, as the paper does it: every run at a study's
// maximum budget is a candidate; the paper's rule (every class F1 >= 0.9 on the test part and
// mean predictive entropy <= 0.1) selects. The report has a Table-2-like summary of the selected
// candidates (or, when none passes, the best by validation loss of each study), the paper's
// figures over all candidates (F1 class 0 vs class 1; ECE per UQ method and architecture;
// entropy per UQ method), as self-contained HTML and as JSON.

#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::clients {

struct Candidate {
  std::string study;  // folder name
  std::string architecture, uq_method, inputs;
  int window = 0, step = 0, subsample = 1;
  std::string config_id;
  nlohmann::json config, metrics;
  double validation_loss = 0;
  bool selected = false;
};

// A study's search progress: its best validation loss after each number of epochs spent.
struct StudyCurve {
  std::string study, method, uq_method;
  std::vector<std::pair<double, double>> best_loss_vs_epochs;
};

// Reads every study under `dir` (dir itself or its sub-folders holding summary.json), and,
// when `curves` is given, each one's loss curve. NotFound when there is none;
// FailedPrecondition naming the file for a corrupt one.
absl::StatusOr<std::vector<Candidate>> collectCandidates(const std::string& dir,
                                                         std::vector<StudyCurve>* curves = nullptr);

nlohmann::json studyReportJson(const std::vector<Candidate>& candidates);
// ReportPage HTML: the table, the paper's figures on category axes, the loss curves and the
// loss against each hyperparameter. NotFound when the chart script is not built.
absl::StatusOr<std::string> studyReportHtml(const std::vector<Candidate>& candidates,
                                            const std::vector<StudyCurve>& curves);

// Writes <dir>/report.html and <dir>/report.json; returns the JSON.
absl::StatusOr<nlohmann::json> writeStudyReport(const std::string& dir);

}  // namespace regolith::clients
