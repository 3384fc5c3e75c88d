#pragma once
// A self-contained HTML report of a classifier evaluation (inline SVG, no scripts, no network):
// metrics table, confusion matrix, reliability diagram, entropy histograms of correct vs
// incorrect windows, and the paper's predictive-accuracy-vs-entropy plot.

#include <string>
#include <vector>

#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/Metrics.h"

namespace regolith::clients {

using classifier::EvaluatedWindows;

std::string evalReportHtml(const std::string& title, const classifier::ClassificationMetrics& m,
                           const std::vector<std::string>& class_names,
                           const EvaluatedWindows& windows);

}  // namespace regolith::clients
