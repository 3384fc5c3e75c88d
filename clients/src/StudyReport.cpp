#include "regolith/clients/StudyReport.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "SvgPlot.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace regolith::clients {
namespace fs = std::filesystem;
namespace {

using svg::escape;
using svg::Plot;

const char* const kColors[] = {"#3b7dd8", "#d8453b", "#2a9d5c", "#e39b2d", "#8a4fc9", "#555555"};

absl::Status readStudy(const fs::path& dir, std::vector<Candidate>& out) {
  nlohmann::json summary, study;
  try {
    std::ifstream(dir / "summary.json") >> summary;
    std::ifstream(dir / "study.json") >> study;
  } catch (const std::exception& e) {
    return absl::FailedPreconditionError(
        absl::StrCat(dir.string(), ": corrupt study files: ", e.what()));
  }
  const double max_budget = study.value("max_budget", 0.0);
  std::ifstream runs(dir / "runs.jsonl");
  std::string line;
  int number = 0;
  while (std::getline(runs, line)) {
    ++number;
    if (line.empty()) continue;
    nlohmann::json r;
    try {
      r = nlohmann::json::parse(line);
    } catch (const std::exception&) {
      continue;  // an interrupted last write; the study itself reports corruption
    }
    if (r.value("failed", true) || std::abs(r.value("budget", 0.0) - max_budget) > 1e-9) continue;
    Candidate c;
    c.study = dir.filename().string();
    c.architecture = summary.value("architecture", "");
    c.uq_method = summary.value("uq_method", "");
    c.inputs = summary.value("inputs", "");
    c.window = summary.value("window", 0);
    c.step = summary.value("step", 0);
    c.subsample = summary.value("subsample", 1);
    c.config_id = r.value("config_id", "");
    c.config = r.value("config", nlohmann::json::object());
    c.metrics = r.value("metrics", nlohmann::json::object());
    c.validation_loss = r.value("loss", INFINITY);
    c.selected = c.metrics.value("selected", false);
    out.push_back(std::move(c));
  }
  return absl::OkStatus();
}

// Per-class F1 as (class, value), from the metrics' f1_per_class object (keyed by class name).
std::vector<std::pair<std::string, double>> f1s(const Candidate& c) {
  std::vector<std::pair<std::string, double>> out;
  const auto v = c.metrics.value("f1_per_class", nlohmann::json::object());
  for (const auto& [name, value] : v.items()) {
    out.emplace_back(name, value.is_number() ? value.get<double>() : 0.0);
  }
  return out;
}

double f1(const Candidate& c, std::size_t k) {
  const auto all = f1s(c);
  return k < all.size() ? all[k].second : 0.0;
}

std::string hyperparameters(const Candidate& c) {
  std::string s;
  for (const auto& [k, v] : c.config.items()) {
    if (k == "dropout") continue;
    absl::StrAppend(&s, s.empty() ? "" : ", ", k, " ",
                    v.is_number() ? absl::StrFormat("%g", v.get<double>()) : v.dump());
  }
  return s;
}

// The rows of the summary table: the selected candidates, else the best of each study.
std::vector<const Candidate*> tableRows(const std::vector<Candidate>& all, bool& any_selected) {
  std::vector<const Candidate*> rows;
  for (const auto& c : all) {
    if (c.selected) rows.push_back(&c);
  }
  any_selected = !rows.empty();
  if (!any_selected) {
    std::map<std::string, const Candidate*> best;
    for (const auto& c : all) {
      auto& b = best[c.study];
      if (!b || c.validation_loss < b->validation_loss) b = &c;
    }
    for (const auto& [study, c] : best) rows.push_back(c);
  }
  std::sort(rows.begin(), rows.end(), [](auto* a, auto* b) {
    return a->metrics.value("accuracy", 0.0) > b->metrics.value("accuracy", 0.0);
  });
  return rows;
}

std::vector<std::string> uqMethods(const std::vector<Candidate>& all) {
  std::vector<std::string> out;
  for (const auto& c : all) {
    if (std::find(out.begin(), out.end(), c.uq_method) == out.end()) out.push_back(c.uq_method);
  }
  return out;
}

std::string f1Scatter(const std::vector<Candidate>& all) {
  std::string x = "F1 class 0", y = "F1 class 1";
  if (!all.empty() && f1s(all.front()).size() >= 2) {
    x = "F1 " + f1s(all.front())[0].first, y = "F1 " + f1s(all.front())[1].first;
  }
  Plot p(0, 1, 0, 1, x, y);
  p.bar(0.9, 1.0, 1.0, "#2a9d5c", 0.08);  // F1 >= 0.9 on both axes lies in this band's top
  const auto methods = uqMethods(all);
  for (const auto& c : all) {
    const auto m = std::find(methods.begin(), methods.end(), c.uq_method) - methods.begin();
    p.point(f1(c, 0), f1(c, 1), kColors[m % 6],
            absl::StrCat(c.study, " ", c.config_id, c.selected ? " (selected)" : ""));
  }
  for (std::size_t m = 0; m < methods.size(); ++m)
    p.legend(static_cast<int>(m), kColors[m % 6], methods[m]);
  return p.done();
}

// Mean of a metric per group, as bars with the group's count.
std::string groupBars(const std::vector<Candidate>& all, const std::string& metric,
                      bool by_architecture, const std::string& ylabel) {
  std::map<std::string, std::pair<double, int>> groups;
  for (const auto& c : all) {
    const auto v = c.metrics.value(metric, nlohmann::json());
    if (!v.is_number()) continue;
    auto& g = groups[by_architecture ? c.uq_method + " / " + c.architecture : c.uq_method];
    g.first += v.get<double>(), ++g.second;
  }
  double top = 1e-3;
  for (const auto& [k, g] : groups) top = std::max(top, g.first / g.second);
  Plot p(0, std::max<double>(1, groups.size()), 0, top * 1.15, "", ylabel);
  int i = 0;
  for (const auto& [k, g] : groups) {
    const double mean = g.first / g.second;
    p.bar(i + 0.15, i + 0.85, mean, kColors[i % 6], 0.8);
    p.text(i + 0.5, mean + top * 0.04, absl::StrFormat("%.3f (n %d)", mean, g.second));
    p.legend(i, kColors[i % 6], k);
    ++i;
  }
  return p.done();
}

}  // namespace

absl::StatusOr<std::vector<Candidate>> collectCandidates(const std::string& dir) {
  std::vector<Candidate> out;
  std::vector<fs::path> studies;
  if (fs::exists(fs::path(dir) / "summary.json")) studies.push_back(dir);
  std::error_code ec;
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_directory() && fs::exists(e.path() / "summary.json")) studies.push_back(e.path());
  }
  if (ec) return absl::NotFoundError(absl::StrCat(dir, ": ", ec.message()));
  std::sort(studies.begin(), studies.end());
  if (studies.empty())
    return absl::NotFoundError(absl::StrCat(dir, ": no finished study (summary.json)"));
  for (const auto& s : studies) {
    if (auto st = readStudy(s, out); !st.ok()) return st;
  }
  return out;
}

nlohmann::json studyReportJson(const std::vector<Candidate>& all) {
  bool any_selected = false;
  const auto rows = tableRows(all, any_selected);
  auto table = nlohmann::json::array();
  for (const auto* c : rows) {
    table.push_back({{"study", c->study},
                     {"architecture", c->architecture},
                     {"uq_method", c->uq_method},
                     {"inputs", c->inputs},
                     {"window", c->window},
                     {"step", c->step},
                     {"subsample", c->subsample},
                     {"config_id", c->config_id},
                     {"config", c->config},
                     {"validation_loss", c->validation_loss},
                     {"selected", c->selected},
                     {"entropy_mean", c->metrics.value("entropy_mean", 0.0)},
                     {"ece_top_label", c->metrics.value("ece_top_label", 0.0)},
                     {"ece_binary", c->metrics.value("ece_binary", nlohmann::json())},
                     {"f1_per_class", c->metrics.value("f1_per_class", nlohmann::json::object())},
                     {"f1_weighted", c->metrics.value("f1_weighted", 0.0)},
                     {"accuracy", c->metrics.value("accuracy", 0.0)}});
  }
  int selected = 0;
  for (const auto& c : all) selected += c.selected;
  return {
      {"candidates", all.size()},
      {"selected", selected},
      {"selection_rule", "every class F1 >= 0.9 and mean predictive entropy <= 0.1 (test part)"},
      {"table_shows",
       any_selected ? "selected candidates" : "best candidate of each study (none selected)"},
      {"table", table}};
}

std::string studyReportHtml(const std::vector<Candidate>& all) {
  bool any_selected = false;
  const auto rows = tableRows(all, any_selected);
  int selected = 0;
  for (const auto& c : all) selected += c.selected;
  std::ostringstream h;
  h << "<!DOCTYPE html><html><head><meta charset=\"utf-8\"><title>Regolith studies</title>"
       "<style>body{font-family:sans-serif;margin:2em;max-width:1100px}table{border-collapse:"
       "collapse;margin:1em 0;font-size:90%}td,th{border:1px solid #ccc;padding:3px 6px;text-align:"
       "right}td.l{text-align:left}figure{display:inline-block;margin:0 1em 1em 0}figcaption{font-"
       "size:90%;color:#333}</style></head><body><h1>Regolith studies</h1>";
  h << absl::StrFormat(
      "<p>%d candidates (runs at each study's maximum budget), %d selected by the "
      "paper's rule: every class F1 &ge; 0.9 and mean predictive entropy &le; 0.1 on "
      "the test part. The table shows %s.</p>",
      all.size(), selected,
      any_selected ? "the selected candidates"
                   : "the best candidate of each study (none is selected)");
  h << "<table><tr><th>study</th><th>UQ</th><th>entropy</th><th>ECE (top label)</th><th>ECE "
       "(binary)</th><th>F1 per class</th><th>weighted F1</th><th>accuracy</th><th>dropout</th>"
       "<th>conv / LSTM hyperparameters</th><th>validation loss</th></tr>";
  for (const auto* c : rows) {
    std::string f1_text;
    for (const auto& [name, value] : f1s(*c)) {
      absl::StrAppend(&f1_text, f1_text.empty() ? "" : "<br>", escape(name), " ",
                      absl::StrFormat("%.4f", value));
    }
    const auto ece_binary = c->metrics.value("ece_binary", nlohmann::json());
    h << absl::StrFormat(
        "<tr><td class=\"l\">%s<br><small>%s, %s, %d/%d%s</small></td><td class=\"l\">%s</td>"
        "<td>%.4f</td><td>%.4f</td><td>%s</td><td>%s</td><td>%.4f</td><td>%.4f</td><td>%.3f</td>"
        "<td class=\"l\">%s</td><td>%.4f</td></tr>",
        escape(c->study), escape(c->architecture), escape(c->inputs), c->window, c->step,
        c->subsample > 1 ? absl::StrCat(" x", c->subsample) : "", escape(c->uq_method),
        c->metrics.value("entropy_mean", 0.0), c->metrics.value("ece_top_label", 0.0),
        ece_binary.is_number() && ece_binary.get<double>() >= 0
            ? absl::StrFormat("%.4f", ece_binary.get<double>())
            : "-",
        f1_text, c->metrics.value("f1_weighted", 0.0), c->metrics.value("accuracy", 0.0),
        c->config.value("dropout", 0.0), escape(hyperparameters(*c)), c->validation_loss);
  }
  h << "</table><h2>All candidates</h2>";
  h << "<figure>" << f1Scatter(all)
    << "<figcaption>F1 of class 0 vs class 1, one point per candidate; the rule needs both &ge; "
       "0.9 (shaded column, upper part).</figcaption></figure>";
  h << "<figure>" << groupBars(all, "ece_top_label", true, "mean top-label ECE")
    << "<figcaption>ECE per UQ method and architecture.</figcaption></figure>";
  h << "<figure>" << groupBars(all, "entropy_mean", false, "mean predictive entropy [nats]")
    << "<figcaption>Entropy per UQ method.</figcaption></figure>";
  h << "</body></html>\n";
  return h.str();
}

absl::StatusOr<nlohmann::json> writeStudyReport(const std::string& dir) {
  auto candidates = collectCandidates(dir);
  if (!candidates.ok()) return candidates.status();
  const auto json = studyReportJson(*candidates);
  std::ofstream(fs::path(dir) / "report.json") << json.dump(2) << "\n";
  std::ofstream html(fs::path(dir) / "report.html");
  html << studyReportHtml(*candidates);
  if (!html) return absl::PermissionDeniedError(absl::StrCat(dir, "/report.html: cannot write"));
  return json;
}

}  // namespace regolith::clients
