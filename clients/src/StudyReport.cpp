#include "regolith/clients/StudyReport.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <map>
#include <set>

#include "regolith/clients/ReportPage.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace regolith::clients {
namespace fs = std::filesystem;
namespace {

using nlohmann::json;
const auto escape = htmlEscape;

absl::Status readStudy(const fs::path& dir, std::vector<Candidate>& out,
                       std::vector<StudyCurve>* curves) {
  nlohmann::json summary, study;
  try {
    std::ifstream(dir / "summary.json") >> summary;
    std::ifstream(dir / "study.json") >> study;
  } catch (const std::exception& e) {
    return absl::FailedPreconditionError(
        absl::StrCat(dir.string(), ": corrupt study files: ", e.what()));
  }
  const double max_budget = study.value("max_budget", 0.0);
  if (curves) {
    StudyCurve curve{dir.filename().string(),
                     summary.value("method", study.value("method", std::string())),
                     summary.value("uq_method", std::string()), {}};
    for (const auto& point : summary.value("best_loss_vs_epochs", json::array())) {
      if (point.is_array() && point.size() == 2 && point[0].is_number() && point[1].is_number())
        curve.best_loss_vs_epochs.emplace_back(point[0].get<double>(), point[1].get<double>());
    }
    curves->push_back(std::move(curve));
  }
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

json f1Scatter(const std::vector<Candidate>& all) {
  std::string x = "F1 class 0", y = "F1 class 1";
  if (!all.empty() && f1s(all.front()).size() >= 2) {
    x = "F1 " + f1s(all.front())[0].first, y = "F1 " + f1s(all.front())[1].first;
  }
  json series = json::array();
  for (const auto& method : uqMethods(all)) {
    json points = json::array();
    for (const auto& c : all) {
      if (c.uq_method != method) continue;
      points.push_back({{"x", f1(c, 0)},
                        {"y", f1(c, 1)},
                        {"note", absl::StrCat(c.study, " ", c.config_id,
                                              c.selected ? " (selected)" : "")}});
    }
    series.push_back({{"label", method}, {"points", points}});
  }
  return {{"id", "f1"},   {"kind", "scatter"}, {"title", "F1 per class, one point per candidate"},
          {"x_label", x}, {"y_label", y},      {"x_min", 0},
          {"x_max", 1},   {"y_min", 0},        {"y_max", 1},
          {"series", series}};
}

// Mean of a metric per group (UQ method, or method and architecture) on a category axis.
json groupBars(const std::vector<Candidate>& all, const std::string& metric, bool by_architecture,
               const std::string& id, const std::string& title, const std::string& ylabel) {
  std::map<std::string, std::pair<double, int>> groups;
  for (const auto& c : all) {
    const auto v = c.metrics.value(metric, json());
    if (!v.is_number()) continue;
    auto& g = groups[by_architecture ? c.uq_method + " / " + c.architecture : c.uq_method];
    g.first += v.get<double>(), ++g.second;
  }
  json categories = json::array(), values = json::array(), notes = json::array();
  for (const auto& [k, g] : groups) {
    categories.push_back(k);
    values.push_back(g.first / g.second);
    notes.push_back(absl::StrFormat("mean of %d candidates", g.second));
  }
  return {{"id", id},
          {"kind", "bars"},
          {"title", title},
          {"y_label", ylabel},
          {"categories", categories},
          {"series", {{{"label", ylabel}, {"values", values}, {"notes", notes}}}}};
}

// The best validation loss a study had found after each number of epochs, one line per study.
json lossCurves(const std::vector<StudyCurve>& curves) {
  json series = json::array();
  for (const auto& c : curves) {
    json points = json::array();
    for (const auto& [epochs, loss] : c.best_loss_vs_epochs) points.push_back({epochs, loss});
    series.push_back({{"label", absl::StrCat(c.study, " (", c.method, ")")},
                      {"points", points},
                      {"stepped", true}});
  }
  return {{"id", "loss-vs-epochs"},
          {"kind", "lines"},
          {"title", "Best validation loss vs epochs spent"},
          {"x_label", "epochs trained, all runs of the study"},
          {"y_label", "best validation loss so far"},
          {"series", series}};
}

// Validation loss against each hyperparameter: a category axis for names and flags, a log
// axis for numbers over more than two decades.
json parameterCharts(const std::vector<Candidate>& all) {
  std::set<std::string> keys;
  for (const auto& c : all)
    for (const auto& [k, v] : c.config.items()) keys.insert(k);
  json charts = json::array();
  for (const auto& key : keys) {
    bool categorical = false;
    double lo = INFINITY, hi = -INFINITY;
    std::set<std::string> categories;
    for (const auto& c : all) {
      const auto v = c.config.value(key, json());
      if (v.is_null()) continue;
      if (v.is_number() && !v.is_boolean()) {
        lo = std::min(lo, v.get<double>()), hi = std::max(hi, v.get<double>());
      } else {
        categorical = true;
      }
      categories.insert(v.is_string() ? v.get<std::string>() : v.dump());
    }
    json series = json::array();
    for (const auto& method : uqMethods(all)) {
      json points = json::array();
      for (const auto& c : all) {
        const auto v = c.config.value(key, json());
        if (c.uq_method != method || v.is_null() || !std::isfinite(c.validation_loss)) continue;
        const json x = categorical ? json(v.is_string() ? v.get<std::string>() : v.dump()) : v;
        points.push_back({{"x", x}, {"y", c.validation_loss}, {"note", c.study}});
      }
      series.push_back({{"label", method}, {"points", points}});
    }
    json chart = {{"id", "parameter-" + key},
                  {"kind", "scatter"},
                  {"title", "Validation loss vs " + key},
                  {"x_label", key},
                  {"y_label", "validation loss"},
                  {"series", series}};
    if (categorical) chart["x_categories"] = json(categories);
    if (!categorical && lo > 0 && hi / lo > 100) chart["x_log"] = true;
    charts.push_back(chart);
  }
  return charts;
}

std::vector<fs::path> studyDirs(const std::string& dir, std::error_code& ec) {
  std::vector<fs::path> studies;
  if (fs::exists(fs::path(dir) / "summary.json")) studies.push_back(dir);
  for (const auto& e : fs::directory_iterator(dir, ec)) {
    if (e.is_directory() && fs::exists(e.path() / "summary.json")) studies.push_back(e.path());
  }
  std::sort(studies.begin(), studies.end());
  return studies;
}

}  // namespace

absl::StatusOr<std::vector<Candidate>> collectCandidates(const std::string& dir,
                                                         std::vector<StudyCurve>* curves) {
  std::vector<Candidate> out;
  std::error_code ec;
  const auto studies = studyDirs(dir, ec);
  if (ec) return absl::NotFoundError(absl::StrCat(dir, ": ", ec.message()));
  if (studies.empty())
    return absl::NotFoundError(absl::StrCat(dir, ": no finished study (summary.json)"));
  for (const auto& s : studies) {
    if (auto st = readStudy(s, out, curves); !st.ok()) return st;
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

absl::StatusOr<std::string> studyReportHtml(const std::vector<Candidate>& all,
                                            const std::vector<StudyCurve>& curves) {
  bool any_selected = false;
  const auto rows = tableRows(all, any_selected);
  int selected = 0;
  for (const auto& c : all) selected += c.selected;
  std::ostringstream h;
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
  h << "</table><h2>All candidates</h2><div class=\"charts\">"
    << chartFigure("f1",
                   "F1 of class 0 vs class 1, one point per candidate (hover for its study); "
                   "the rule needs both &ge; 0.9.")
    << chartFigure("ece", "Top-label ECE per UQ method and architecture (hover: how many).")
    << chartFigure("entropy", "Mean predictive entropy per UQ method.")
    << chartFigure("loss-vs-epochs",
                   "Each study's best validation loss against the epochs it had spent, over "
                   "all its runs: how fast each search method finds a good model.");
  json charts = {f1Scatter(all),
                 groupBars(all, "ece_top_label", true, "ece", "Calibration per method",
                           "mean top-label ECE"),
                 groupBars(all, "entropy_mean", false, "entropy", "Entropy per UQ method",
                           "mean predictive entropy [nats]"),
                 lossCurves(curves)};
  for (auto& chart : parameterCharts(all)) {
    h << chartFigure(chart["id"], "Validation loss of every candidate against " +
                                      escape(chart["x_label"].get<std::string>()) + ".");
    charts.push_back(std::move(chart));
  }
  h << "</div>";
  ReportPage page;
  page.title = "Regolith studies";
  page.facts = {{"studies", std::to_string(curves.size())},
                {"candidates", std::to_string(all.size())},
                {"made", utcNow()}};
  page.body_html = h.str();
  page.charts = std::move(charts);
  return renderReport(page);
}

absl::StatusOr<nlohmann::json> writeStudyReport(const std::string& dir) {
  std::vector<StudyCurve> curves;
  auto candidates = collectCandidates(dir, &curves);
  if (!candidates.ok()) return candidates.status();
  const auto json = studyReportJson(*candidates);
  std::ofstream(fs::path(dir) / "report.json") << json.dump(2) << "\n";
  auto html = studyReportHtml(*candidates, curves);
  if (!html.ok()) return html.status();
  if (auto s = writeText((fs::path(dir) / "report.html").string(), *html); !s.ok()) return s;
  return json;
}

}  // namespace regolith::clients
