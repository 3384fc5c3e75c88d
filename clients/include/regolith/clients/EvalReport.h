#pragma once
// A self-contained HTML report of a classifier evaluation (ReportPage: Chart.js inlined, no
// network): what was evaluated on which data and when, the metrics table, confusion matrix,
// reliability diagram with the ECE and per-bin counts, entropy histograms of correct vs
// incorrect windows, the paper's accuracy-vs-entropy plot and the accuracy-coverage curve.

#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "nlohmann/json.hpp"
#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/Metrics.h"

namespace regolith::clients {

using classifier::EvaluatedWindows;

struct EvalReportHeader {
  std::string title;
  std::string model;    // bundle directory
  std::string dataset;  // spec or folder evaluated on
  std::string created_utc;  // when the report was made; empty: now
};

// The charts as ReportPage specs (reliability, entropy, accuracy vs entropy, coverage).
nlohmann::json evalCharts(const classifier::ClassificationMetrics& m, int classes,
                          const EvaluatedWindows& windows);

// NotFound when the chart script is not built (see ReportPage.h).
absl::StatusOr<std::string> evalReportHtml(const EvalReportHeader& header,
                                           const classifier::ClassificationMetrics& m,
                                           const std::vector<std::string>& class_names,
                                           const EvaluatedWindows& windows);

}  // namespace regolith::clients
