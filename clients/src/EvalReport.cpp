#include "regolith/clients/EvalReport.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "SvgPlot.h"
#include "absl/strings/str_format.h"

namespace regolith::clients {
namespace {

using svg::escape;
using svg::Plot;

std::string reliabilityDiagram(const std::vector<float>& confidence,
                               const std::vector<bool>& correct, int classes) {
  constexpr int kBins = 15;  // as the top-label ECE
  std::vector<double> conf(kBins, 0), acc(kBins, 0);
  std::vector<int> count(kBins, 0);
  for (std::size_t i = 0; i < confidence.size(); ++i) {
    const int b = std::min(kBins - 1, static_cast<int>(confidence[i] * kBins));
    conf[b] += confidence[i], acc[b] += correct[i], ++count[b];
  }
  Plot p(1.0 / classes, 1, 0, 1, "confidence (top-label probability)", "accuracy");
  p.polyline({{1.0 / classes, 1.0 / classes}, {1, 1}}, "#888", "4 3");
  for (int b = 0; b < kBins; ++b) {
    if (count[b] == 0) continue;
    const double lo = static_cast<double>(b) / kBins, hi = static_cast<double>(b + 1) / kBins;
    p.bar(std::max(lo, 1.0 / classes), hi, acc[b] / count[b], "#3b7dd8", 0.8);
  }
  p.legend(0, "#3b7dd8", "accuracy per confidence bin (15 bins)");
  p.legend(1, "#888", "perfect calibration");
  return p.done();
}

std::string entropyHistograms(const std::vector<float>& entropy, const std::vector<bool>& correct,
                              int classes) {
  constexpr int kBins = 20;
  const double hmax = std::log(static_cast<double>(classes));
  std::vector<double> right(kBins, 0), wrong(kBins, 0);
  double n_right = 0, n_wrong = 0;
  for (std::size_t i = 0; i < entropy.size(); ++i) {
    const int b = std::clamp(static_cast<int>(entropy[i] / hmax * kBins), 0, kBins - 1);
    (correct[i] ? right : wrong)[b] += 1;
    (correct[i] ? n_right : n_wrong) += 1;
  }
  double top = 0.05;
  for (int b = 0; b < kBins; ++b) {
    right[b] /= std::max(1.0, n_right), wrong[b] /= std::max(1.0, n_wrong);
    top = std::max({top, right[b], wrong[b]});
  }
  Plot p(0, hmax, 0, top, "predictive entropy [nats]", "fraction of windows");
  for (int b = 0; b < kBins; ++b) {
    const double lo = hmax * b / kBins, hi = hmax * (b + 1) / kBins;
    p.bar(lo, hi, right[b], "#2a9d5c", 0.55);
    p.bar(lo, hi, wrong[b], "#d8453b", 0.55);
  }
  p.legend(0, "#2a9d5c", absl::StrFormat("correct (%d)", static_cast<int>(n_right)));
  p.legend(1, "#d8453b", absl::StrFormat("incorrect (%d)", static_cast<int>(n_wrong)));
  return p.done();
}

// The paper's plot: accuracy of the windows whose entropy is at most a threshold, and the
// fraction of windows kept, against the threshold.
std::string accuracyVsEntropy(const std::vector<float>& entropy, const std::vector<bool>& correct,
                              int classes) {
  const double hmax = std::log(static_cast<double>(classes));
  std::vector<std::size_t> order(entropy.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(), [&](auto a, auto b) { return entropy[a] < entropy[b]; });
  std::vector<std::pair<double, double>> acc, kept;
  double right = 0;
  for (std::size_t j = 0; j < order.size(); ++j) {
    right += correct[order[j]];
    const bool last_of_value = j + 1 == order.size() || entropy[order[j + 1]] > entropy[order[j]];
    if (!last_of_value) continue;
    acc.emplace_back(entropy[order[j]], right / static_cast<double>(j + 1));
    kept.emplace_back(entropy[order[j]], static_cast<double>(j + 1) / order.size());
  }
  Plot p(0, hmax, 0, 1, "entropy threshold [nats]", "accuracy / fraction kept");
  p.polyline(acc, "#3b7dd8");
  p.polyline(kept, "#e39b2d", "5 3");
  p.legend(0, "#3b7dd8", "accuracy of windows with entropy <= threshold");
  p.legend(1, "#e39b2d", "fraction of windows kept");
  return p.done();
}

std::string confusionTable(const classifier::ClassificationMetrics& m,
                           const std::vector<std::string>& names) {
  std::ostringstream t;
  t << "<table class=\"cm\"><tr><th>true \\ predicted</th>";
  for (const auto& n : names) t << "<th>" << escape(n) << "</th>";
  t << "</tr>";
  for (std::size_t r = 0; r < m.confusion.size(); ++r) {
    int total = 0;
    for (int v : m.confusion[r]) total += v;
    t << "<tr><th>" << escape(names[r]) << "</th>";
    for (std::size_t c = 0; c < m.confusion[r].size(); ++c) {
      const double share = total ? static_cast<double>(m.confusion[r][c]) / total : 0;
      const int shade = 255 - static_cast<int>(share * 160);
      t << absl::StrFormat(
          "<td style=\"background:rgb(%d,%d,255)\">%d<br><small>%.1f %%</small></td>", shade, shade,
          m.confusion[r][c], 100 * share);
    }
    t << "</tr>";
  }
  t << "</table>";
  return t.str();
}

}  // namespace

std::string evalReportHtml(const std::string& title, const classifier::ClassificationMetrics& m,
                           const std::vector<std::string>& names, const EvaluatedWindows& w) {
  const int classes = static_cast<int>(names.size());
  std::vector<float> confidence, entropy;
  std::vector<bool> correct;
  for (int i = 0; i < w.prediction.windows(); ++i) {
    confidence.push_back(w.prediction.mean_probabilities.row(i).maxCoeff());
    entropy.push_back(w.prediction.predictive_entropy[i]);
    correct.push_back(w.prediction.predictedClass(i) == w.labels[static_cast<std::size_t>(i)]);
  }
  std::ostringstream h;
  h << "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>" << escape(title)
    << "</title><style>body{font-family:sans-serif;margin:2em;max-width:960px}"
       "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #ccc;padding:4px 8px;"
       "text-align:right}.cm td{text-align:center;min-width:5em}figure{display:inline-block;"
       "margin:0 1em 1em 0}figcaption{font-size:90%;color:#333}</style></head><body>";
  h << "<h1>" << escape(title) << "</h1>";
  h << absl::StrFormat(
      "<p>%d test windows, %d passes per prediction. Selected by the paper's rule "
      "(every class F1 &ge; 0.9 and mean entropy &le; 0.1): <b>%s</b>.</p>",
      m.windows, w.prediction.mc_samples, m.selected ? "yes" : "no");
  h << "<table><tr><th>metric</th><th>value</th></tr>";
  const auto row = [&](const std::string& k, double v) {
    h << absl::StrFormat("<tr><td style=\"text-align:left\">%s</td><td>%.4f</td></tr>", k, v);
  };
  row("accuracy", m.accuracy);
  row("weighted F1", m.f1_weighted);
  for (int k = 0; k < classes; ++k) {
    row("F1 " + escape(names[k]) + " (precision / recall " +
            absl::StrFormat("%.3f / %.3f", m.precision_per_class[k], m.recall_per_class[k]) + ")",
        m.f1_per_class[k]);
  }
  row("ECE, top label (15 bins)", m.ece_top_label);
  if (m.ece_binary >= 0) row("ECE, binary over p(" + escape(names[1]) + ") (paper)", m.ece_binary);
  row("Brier score", m.brier);
  row("NLL [nats]", m.nll);
  row("mean predictive entropy [nats]", m.entropy_mean);
  row("mean mutual information [nats]", m.mutual_info_mean);
  row("mean entropy, correct windows", m.entropy_correct_mean);
  row("mean entropy, incorrect windows", m.entropy_incorrect_mean);
  row("AUROC(entropy &rarr; error)", m.auroc_error_entropy);
  row("AUROC(MI &rarr; error)", m.auroc_error_mutual_information);
  row("accuracy at 90 % coverage", m.accuracy_at_90_coverage);
  row("accuracy at 80 % coverage", m.accuracy_at_80_coverage);
  h << "</table>";
  h << "<h2>Confusion matrix</h2>" << confusionTable(m, names);
  h << "<h2>Calibration and uncertainty</h2>";
  h << "<figure>" << reliabilityDiagram(confidence, correct, classes)
    << "<figcaption>Reliability diagram: bars below the diagonal are over-confident.</figcaption>"
       "</figure>";
  h << "<figure>" << entropyHistograms(entropy, correct, classes)
    << "<figcaption>Predictive entropy of correct vs incorrect windows (each normalised to its "
       "own count): errors should sit to the right.</figcaption></figure>";
  h << "<figure>" << accuracyVsEntropy(entropy, correct, classes)
    << "<figcaption>Predictive accuracy vs entropy: accuracy of the windows at or below an "
       "entropy threshold.</figcaption></figure>";
  h << "</body></html>\n";
  return h.str();
}

}  // namespace regolith::clients
