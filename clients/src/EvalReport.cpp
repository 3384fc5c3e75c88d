#include "regolith/clients/EvalReport.h"

#include <algorithm>
#include <cmath>
#include <sstream>

#include "absl/strings/str_format.h"
#include "regolith/clients/ReportPage.h"

namespace regolith::clients {
namespace {

using nlohmann::json;

struct Scored {
  std::vector<float> confidence, entropy;
  std::vector<bool> correct;
};

Scored score(const EvaluatedWindows& w) {
  Scored s;
  for (int i = 0; i < w.prediction.windows(); ++i) {
    s.confidence.push_back(w.prediction.mean_probabilities.row(i).maxCoeff());
    s.entropy.push_back(w.prediction.predictive_entropy[i]);
    s.correct.push_back(w.prediction.predictedClass(i) == w.labels[static_cast<std::size_t>(i)]);
  }
  return s;
}

json reliabilityDiagram(const Scored& s, int classes, double ece) {
  constexpr int kBins = 15;  // as the top-label ECE
  std::vector<double> acc(kBins, 0);
  std::vector<int> count(kBins, 0);
  for (std::size_t i = 0; i < s.confidence.size(); ++i) {
    const int b = std::min(kBins - 1, static_cast<int>(s.confidence[i] * kBins));
    acc[b] += s.correct[i], ++count[b];
  }
  json bins = json::array();
  for (int b = 0; b < kBins; ++b) {
    bins.push_back({{"lo", static_cast<double>(b) / kBins},
                    {"hi", static_cast<double>(b + 1) / kBins},
                    {"accuracy", count[b] ? acc[b] / count[b] : 0.0},
                    {"count", count[b]}});
  }
  return {{"id", "reliability"},
          {"kind", "reliability"},
          {"title", absl::StrFormat("Reliability: top-label ECE %.3f over %d bins", ece, kBins)},
          {"x_min", std::floor(10.0 / classes) / 10},
          {"bins", bins}};
}

json entropyHistograms(const Scored& s, int classes) {
  constexpr int kBins = 20;
  const double hmax = std::log(static_cast<double>(classes));
  std::vector<double> right(kBins, 0), wrong(kBins, 0);
  double n_right = 0, n_wrong = 0;
  for (std::size_t i = 0; i < s.entropy.size(); ++i) {
    const int b = std::clamp(static_cast<int>(s.entropy[i] / hmax * kBins), 0, kBins - 1);
    (s.correct[i] ? right : wrong)[b] += 1;
    (s.correct[i] ? n_right : n_wrong) += 1;
  }
  json categories = json::array();
  for (int b = 0; b < kBins; ++b) {
    right[b] /= std::max(1.0, n_right), wrong[b] /= std::max(1.0, n_wrong);
    categories.push_back(absl::StrFormat("%.2f", hmax * (b + 0.5) / kBins));
  }
  return {
      {"id", "entropy"},
      {"kind", "bars"},
      {"title", "Predictive entropy of correct and incorrect windows"},
      {"x_label", "predictive entropy [nats], bin centre"},
      {"y_label", "fraction of the group's windows"},
      {"categories", categories},
      {"series",
       {{{"label", absl::StrFormat("correct (%d)", static_cast<int>(n_right))}, {"values", right}},
        {{"label", absl::StrFormat("incorrect (%d)", static_cast<int>(n_wrong))},
         {"values", wrong}}}}};
}

// The paper's plot (accuracy of the windows at or below an entropy threshold, and the share
// kept) and the accuracy-coverage curve (the most certain windows first).
std::pair<json, json> coverageCurves(const Scored& s, int classes) {
  std::vector<std::size_t> order(s.entropy.size());
  for (std::size_t i = 0; i < order.size(); ++i) order[i] = i;
  std::sort(order.begin(), order.end(),
            [&](auto a, auto b) { return s.entropy[a] < s.entropy[b]; });
  json acc = json::array(), kept = json::array(), coverage = json::array();
  double right = 0;
  const std::size_t every = std::max<std::size_t>(1, order.size() / 400);  // <= ~400 points
  for (std::size_t j = 0; j < order.size(); ++j) {
    right += s.correct[order[j]];
    const bool last_of_value =
        j + 1 == order.size() || s.entropy[order[j + 1]] > s.entropy[order[j]];
    if (!last_of_value || (j % every != 0 && j + 1 != order.size())) continue;
    const double n = static_cast<double>(j + 1);
    acc.push_back({s.entropy[order[j]], right / n});
    kept.push_back({s.entropy[order[j]], n / order.size()});
    coverage.push_back({n / order.size(), right / n});
  }
  const double hmax = std::log(static_cast<double>(classes));
  json paper = {{"id", "accuracy-vs-entropy"},
                {"kind", "lines"},
                {"title", "Predictive accuracy vs entropy threshold (the paper's plot)"},
                {"x_label", "entropy threshold [nats]"},
                {"y_label", "accuracy / share kept"},
                {"x_min", 0},
                {"x_max", hmax},
                {"y_min", 0},
                {"y_max", 1},
                {"series",
                 {{{"label", "accuracy of windows with entropy <= threshold"},
                   {"points", acc},
                   {"stepped", true}},
                  {{"label", "share of windows kept"},
                   {"points", kept},
                   {"dashed", true},
                   {"stepped", true}}}}};
  json curve = {{"id", "coverage"},
                {"kind", "lines"},
                {"title", "Accuracy vs coverage (most certain windows first)"},
                {"x_label", "coverage (share of windows answered)"},
                {"y_label", "accuracy of those answered"},
                {"x_min", 0},
                {"x_max", 1},
                {"series", {{{"label", "selective accuracy"}, {"points", coverage}}}}};
  return {paper, curve};
}

std::string confusionTable(const classifier::ClassificationMetrics& m,
                           const std::vector<std::string>& names) {
  std::ostringstream t;
  t << "<table class=\"cm\"><tr><th>true \\ predicted</th>";
  for (const auto& n : names) t << "<th>" << htmlEscape(n) << "</th>";
  t << "</tr>";
  for (std::size_t r = 0; r < m.confusion.size(); ++r) {
    int total = 0;
    for (int v : m.confusion[r]) total += v;
    t << "<tr><th>" << htmlEscape(names[r]) << "</th>";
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

json evalCharts(const classifier::ClassificationMetrics& m, int classes,
                const EvaluatedWindows& windows) {
  const Scored s = score(windows);
  auto [paper, coverage] = coverageCurves(s, classes);
  return json::array({reliabilityDiagram(s, classes, m.ece_top_label),
                      entropyHistograms(s, classes), paper, coverage});
}

absl::StatusOr<std::string> evalReportHtml(const EvalReportHeader& header,
                                           const classifier::ClassificationMetrics& m,
                                           const std::vector<std::string>& names,
                                           const EvaluatedWindows& w) {
  const int classes = static_cast<int>(names.size());
  ReportPage page;
  page.title = header.title;
  if (!header.model.empty()) page.facts.emplace_back("model", header.model);
  if (!header.dataset.empty()) page.facts.emplace_back("dataset", header.dataset);
  page.facts.emplace_back("made", header.created_utc.empty() ? utcNow() : header.created_utc);
  std::ostringstream h;
  h << absl::StrFormat(
      "<p>%d test windows, %d passes per prediction. Selected by the paper's rule "
      "(every class F1 &ge; 0.9 and mean entropy &le; 0.1): <b>%s</b>.</p>",
      m.windows, w.prediction.mc_samples, m.selected ? "yes" : "no");
  h << "<table><tr><th class=\"l\">metric</th><th>value</th></tr>";
  // NaN: an empty group (no incorrect window) or an AUROC with no errors to rank.
  const auto row = [&](const std::string& k, double v) {
    h << absl::StrFormat("<tr><td class=\"l\">%s</td><td>%s</td></tr>", k,
                         std::isnan(v) ? "n/a" : absl::StrFormat("%.4f", v));
  };
  row("accuracy", m.accuracy);
  row("weighted F1", m.f1_weighted);
  for (int k = 0; k < classes; ++k) {
    row("F1 " + htmlEscape(names[k]) + " (precision / recall " +
            absl::StrFormat("%.3f / %.3f", m.precision_per_class[k], m.recall_per_class[k]) + ")",
        m.f1_per_class[k]);
  }
  row("ECE, top label (15 bins)", m.ece_top_label);
  row("ECE a calibrated model would show on these windows", m.ece_top_label_floor);
  if (m.ece_binary >= 0)
    row("ECE, binary over p(" + htmlEscape(names[1]) + ") (paper)", m.ece_binary);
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
  h << "<h2>Calibration and uncertainty</h2><div class=\"charts\">"
    << chartFigure("reliability",
                   "Accuracy per confidence bin (bars) against perfect calibration (dashed); "
                   "the dots count the windows in each bin (right axis). Bars below the "
                   "diagonal are over-confident.")
    << chartFigure("entropy",
                   "Predictive entropy of correct vs incorrect windows, each normalised to its "
                   "own count: errors should sit to the right.")
    << chartFigure("accuracy-vs-entropy",
                   "Accuracy of the windows at or below an entropy threshold, and the share "
                   "of windows kept.")
    << chartFigure("coverage", "Selective accuracy: answer only the most certain share of windows.")
    << "</div>";
  page.body_html = h.str();
  page.charts = evalCharts(m, classes, w);
  return renderReport(page);
}

}  // namespace regolith::clients
