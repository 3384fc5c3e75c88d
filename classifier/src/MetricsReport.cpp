#include "regolith/classifier/MetricsReport.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"

namespace regolith::classifier {
namespace {

// NaN (an empty TP/TN/FP/FN group, an AUROC with nothing to rank) is not JSON: such keys are null.
nlohmann::json jsonNumber(double v) {
  return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v);
}

}  // namespace

nlohmann::json metricsJson(const ClassificationMetrics& m,
                           const std::vector<std::string>& classes) {
  const auto perClass = [&](const std::vector<double>& v) {
    nlohmann::json j = nlohmann::json::object();
    for (std::size_t k = 0; k < v.size(); ++k) j[classes[k]] = v[k];
    return j;
  };
  nlohmann::json j = {
      {"windows", m.windows},
      {"accuracy", m.accuracy},
      {"precision_per_class", perClass(m.precision_per_class)},
      {"recall_per_class", perClass(m.recall_per_class)},
      {"f1_per_class", perClass(m.f1_per_class)},
      {"f1_weighted", m.f1_weighted},
      {"ece_top_label", m.ece_top_label},
      {"ece_top_label_floor", m.ece_top_label_floor},
      {"brier", m.brier},
      {"nll", m.nll},
      {"entropy_mean", m.entropy_mean},
      {"mutual_info_mean", m.mutual_info_mean},
      {"entropy_correct_mean", jsonNumber(m.entropy_correct_mean)},
      {"entropy_incorrect_mean", jsonNumber(m.entropy_incorrect_mean)},
      {"auroc_error_entropy", jsonNumber(m.auroc_error_entropy)},
      {"auroc_error_mutual_information", jsonNumber(m.auroc_error_mutual_information)},
      {"accuracy_at_90_coverage", m.accuracy_at_90_coverage},
      {"accuracy_at_80_coverage", m.accuracy_at_80_coverage},
      {"selected", m.selected},
      {"confusion", m.confusion}};
  if (classes.size() == 2) {
    j["ece_binary"] = m.ece_binary;
    j["entropy_tp"] = jsonNumber(m.entropy_tp);
    j["entropy_tn"] = jsonNumber(m.entropy_tn);
    j["entropy_fp"] = jsonNumber(m.entropy_fp);
    j["entropy_fn"] = jsonNumber(m.entropy_fn);
  }
  return j;
}

absl::StatusOr<ClassificationMetrics> metricsFromJson(const nlohmann::json& j,
                                                      const std::vector<std::string>& classes) {
  ClassificationMetrics m;
  // null stands for NaN, as metricsJson writes it.
  const auto num = [&](const char* key) {
    const auto& v = j.at(key);
    return v.is_null() ? std::nan("") : v.get<double>();
  };
  const auto perClass = [&](const char* key) {
    std::vector<double> v;
    for (const auto& c : classes) v.push_back(j.at(key).at(c).get<double>());
    return v;
  };
  try {
    m.windows = j.at("windows").get<int>();
    m.accuracy = num("accuracy");
    m.precision_per_class = perClass("precision_per_class");
    m.recall_per_class = perClass("recall_per_class");
    m.f1_per_class = perClass("f1_per_class");
    m.f1_weighted = num("f1_weighted");
    m.ece_top_label = num("ece_top_label");
    // Absent from metrics written before the floor was computed.
    m.ece_top_label_floor = j.contains("ece_top_label_floor") ? num("ece_top_label_floor") : 0;
    m.brier = num("brier");
    m.nll = num("nll");
    m.entropy_mean = num("entropy_mean");
    m.mutual_info_mean = num("mutual_info_mean");
    m.entropy_correct_mean = num("entropy_correct_mean");
    m.entropy_incorrect_mean = num("entropy_incorrect_mean");
    m.auroc_error_entropy = num("auroc_error_entropy");
    m.auroc_error_mutual_information = num("auroc_error_mutual_information");
    m.accuracy_at_90_coverage = num("accuracy_at_90_coverage");
    m.accuracy_at_80_coverage = num("accuracy_at_80_coverage");
    m.selected = j.at("selected").get<bool>();
    m.confusion = j.at("confusion").get<std::vector<std::vector<int>>>();
    if (classes.size() == 2) {
      m.ece_binary = num("ece_binary");
      m.entropy_tp = num("entropy_tp");
      m.entropy_tn = num("entropy_tn");
      m.entropy_fp = num("entropy_fp");
      m.entropy_fn = num("entropy_fn");
    }
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("metrics: ", e.what()));
  }
  return m;
}

std::string aurocText(double auroc) {
  return std::isnan(auroc) ? "n/a (no errors to rank)" : absl::StrFormat("%.3f", auroc);
}

void printMetrics(std::ostream& out, const ClassificationMetrics& m,
                  const std::vector<std::string>& classes) {
  out << absl::StrFormat(
      "  windows %d  accuracy %.3f  weighted F1 %.3f  ECE %.3f (a calibrated model's: %.3f)  "
      "entropy %.3f  MI %.4f\n",
      m.windows, m.accuracy, m.f1_weighted, m.ece_top_label, m.ece_top_label_floor, m.entropy_mean,
      m.mutual_info_mean);
  out << absl::StrFormat(
      "  Brier %.4f  NLL %.4f  AUROC(entropy -> error) %s  AUROC(MI -> error) %s  accuracy "
      "at 90%% / 80%% coverage %.3f / %.3f\n"
      "  %s\n",
      m.brier, m.nll, aurocText(m.auroc_error_entropy), aurocText(m.auroc_error_mutual_information),
      m.accuracy_at_90_coverage, m.accuracy_at_80_coverage,
      m.selected ? "selected: every class F1 >= 0.9 and mean entropy <= 0.1"
                 : "not selected (paper's rule)");
  for (std::size_t k = 0; k < classes.size(); ++k) {
    out << absl::StrFormat("    %-8s F1 %.3f  confusion", classes[k], m.f1_per_class[k]);
    for (int v : m.confusion[k]) out << ' ' << v;
    out << '\n';
  }
}

void printUnseen(std::ostream& out, const UnseenTerrain& u) {
  out << absl::StrFormat(
      "  unseen terrain (%s): %d windows, AUROC(entropy -> unseen) %.3f, AUROC(MI -> unseen) "
      "%.3f\n",
      absl::StrJoin(u.classes, ", "), u.windows, u.auroc_entropy, u.auroc_mutual_information);
  if (u.auroc_novelty) {
    out << absl::StrFormat(
        "  novelty score: AUROC(novelty -> unseen) %.3f, %.1f %% of unseen windows flagged\n",
        *u.auroc_novelty, 100.0 * u.flagged_share.value_or(0));
  }
}

void printKnownFlagged(std::ostream& out, double share) {
  out << absl::StrFormat("  novelty flag: %.1f %% of known-terrain windows (false alarms)\n",
                         100.0 * share);
}

void printTemperatureAtBound(std::ostream& out) {
  out << absl::StrFormat(
      "  the temperature is at its lower bound (%g): the validation windows have too few errors "
      "to calibrate on, so every pass is sharpened to a near one-hot vote, which is "
      "overconfident on data unlike them (new drives; README, \"What the temperature buys\"); "
      "a narrower --temperature-prior holds it nearer 1, --no-temperature at 1\n",
      kMinTemperature);
}

void printNoveltyQuantilesRecomputed(std::ostream& out, int validation_windows) {
  out << absl::StrFormat(
      "  (this bundle predates the validation statistic's quantiles: recomputed from its %d "
      "validation windows under this run's MC passes)\n",
      validation_windows);
}

void printPartTrainedOn(std::ostream& out, SplitPart part) {
  out << (part == SplitPart::kValidation
              ? "  note: the network was trained again on training + validation "
                "(provenance windows.retrained_on_validation), so these windows are not held out: "
                "their figures flatter it\n"
              : "  note: the network trained on these windows: their figures flatter it\n");
}

void printOffsetSpread(std::ostream& out, const std::vector<std::string>& channels,
                       const std::vector<double>& spread,
                       const std::vector<double>& member_scales) {
  if (spread.empty()) return;
  std::vector<std::string> cells;
  for (std::size_t c = 0; c < spread.size(); ++c) {
    cells.push_back(absl::StrFormat("%s %.3f", c < channels.size() ? channels[c] : "?", spread[c]));
  }
  out << "  augmentation offsets (measured per channel, normalised units): "
      << absl::StrJoin(cells, ", ");
  if (!member_scales.empty()) {
    out << "; the members draw with it times "
        << absl::StrJoin(member_scales, ", ", [](std::string* o, double k) {
             absl::StrAppend(o, absl::StrFormat("%g", k));
           });
  }
  out << "\n";
}

nlohmann::json unseenJson(const UnseenTerrain& u) {
  return {{"classes", u.classes},
          {"windows", u.windows},
          {"auroc_entropy", u.auroc_entropy},
          {"auroc_mutual_information", u.auroc_mutual_information},
          {"auroc_novelty", u.auroc_novelty ? nlohmann::json(*u.auroc_novelty) : nlohmann::json()},
          {"flagged_share", u.flagged_share ? nlohmann::json(*u.flagged_share) : nlohmann::json()}};
}

absl::StatusOr<UnseenTerrain> unseenFromJson(const nlohmann::json& j) {
  UnseenTerrain u;
  const auto optional = [&](const char* key) {
    const auto& v = j.at(key);
    return v.is_null() ? std::nullopt : std::optional<double>(v.get<double>());
  };
  try {
    u.classes = j.at("classes").get<std::vector<std::string>>();
    u.windows = j.at("windows").get<int>();
    u.auroc_entropy = j.at("auroc_entropy").get<double>();
    u.auroc_mutual_information = j.at("auroc_mutual_information").get<double>();
    u.auroc_novelty = optional("auroc_novelty");
    u.flagged_share = optional("flagged_share");
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("unseen_terrain: ", e.what()));
  }
  return u;
}

nlohmann::json outcomesJson(const std::vector<WindowOutcome>& outcomes) {
  auto rows = nlohmann::json::array();
  for (const auto& o : outcomes) {
    rows.push_back({o.confidence, o.true_probability, o.predictive_entropy, o.mutual_information,
                    o.correct ? 1 : 0});
  }
  return rows;
}

absl::StatusOr<std::vector<WindowOutcome>> outcomesFromJson(const nlohmann::json& j) {
  if (!j.is_array()) return absl::InvalidArgumentError("outcomes: not an array");
  std::vector<WindowOutcome> out;
  for (std::size_t i = 0; i < j.size(); ++i) {
    const auto& row = j[i];
    if (!row.is_array() || row.size() != 5 ||
        !std::all_of(row.begin(), row.end(), [](const auto& v) { return v.is_number(); })) {
      return absl::InvalidArgumentError(
          absl::StrCat("outcomes row ", i, ": expected 5 numbers, got ", row.dump()));
    }
    out.push_back({row[0].get<float>(), row[1].get<float>(), row[2].get<float>(),
                   row[3].get<float>(), row[4].get<int>() != 0});
  }
  return out;
}

nlohmann::json crossValidationJson(const CrossValidation& cv) {
  nlohmann::json out = {{"folds", cv.per_fold.size()},
                        {"auroc_folds", cv.auroc_folds},
                        {"unseen_folds", cv.unseen_folds},
                        {"novelty_folds", cv.novelty_folds},
                        {"split_by", splitByName(cv.split_by)}};
  for (const auto& [name, figure] :
       {std::pair<const char*, const MeanStd*>{"accuracy", &cv.accuracy},
        {"f1_weighted", &cv.f1_weighted},
        {"ece_top_label", &cv.ece_top_label},
        {"ece_top_label_floor", &cv.ece_top_label_floor},
        {"auroc_error_entropy", &cv.auroc_error_entropy},
        {"auroc_error_mutual_information", &cv.auroc_error_mutual_information},
        {"accuracy_counting_unseen", &cv.accuracy_counting_unseen}}) {
    out[std::string(name) + "_mean"] = jsonNumber(figure->mean);
    out[std::string(name) + "_std"] = jsonNumber(figure->std);
  }
  if (cv.novelty_folds > 0) {  // no mean to write when no fold has a novelty model
    out["known_flagged_share_mean"] = cv.known_flagged_share.mean;
    out["known_flagged_share_std"] = cv.known_flagged_share.std;
  }
  auto folds = nlohmann::json::array();
  for (const auto& f : cv.per_fold) {
    auto j = metricsJson(f.test, f.class_names);
    j["class_names"] = f.class_names;
    if (f.unseen) j["unseen_terrain"] = unseenJson(*f.unseen);
    if (f.known_flagged_share) j["known_flagged_share"] = *f.known_flagged_share;
    folds.push_back(std::move(j));
  }
  out["per_fold"] = folds;
  if (const auto& p = cv.out_of_fold; p.windows > 0) {
    out["out_of_fold"] = {
        {"windows", p.windows},
        {"accuracy", p.accuracy},
        {"ece_top_label", p.ece_top_label},
        {"ece_top_label_floor", p.ece_top_label_floor},
        {"nll", p.nll},
        {"auroc_error_entropy", jsonNumber(p.auroc_error_entropy)},
        {"auroc_error_mutual_information", jsonNumber(p.auroc_error_mutual_information)}};
  }
  return out;
}

}  // namespace regolith::classifier
