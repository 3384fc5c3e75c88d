// bundle.yaml's `novelty:` section (NoveltyYaml.h).
#include "NoveltyYaml.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <optional>
#include <vector>

#include "YamlFields.h"
#include "absl/strings/str_cat.h"

namespace regolith::classifier {
namespace fs = std::filesystem;
namespace {

// Quantile knots as read from `key`: finite and ascending, and not empty unless `may_be_empty`.
absl::StatusOr<ScoreQuantiles> checkedKnots(std::vector<double> knots, const std::string& key,
                                            const std::string& yaml_path, bool may_be_empty) {
  const bool finite =
      std::all_of(knots.begin(), knots.end(), [](double v) { return std::isfinite(v); });
  if ((knots.empty() && !may_be_empty) || !finite || !std::is_sorted(knots.begin(), knots.end())) {
    return absl::InvalidArgumentError(
        absl::StrCat(yaml_path, ": novelty.", key, " must be finite and ascending"));
  }
  return ScoreQuantiles(std::move(knots));
}

// `waveform_class_quantiles`: one list per class of the model, empty where the class had too
// few validation windows.
absl::StatusOr<std::vector<ScoreQuantiles>> readClassQuantiles(const YAML::Node& node,
                                                               const std::string& yaml_path,
                                                               int classes) {
  constexpr const char* kKey = "waveform_class_quantiles";
  std::vector<ScoreQuantiles> out;
  if (!node[kKey]) return out;
  auto lists = required<std::vector<std::vector<double>>>(node, kKey, yaml_path);
  if (!lists.ok()) return lists.status();
  if (static_cast<int>(lists->size()) != classes) {
    return absl::InvalidArgumentError(absl::StrCat(
        yaml_path, ": novelty.", kKey, " has ", lists->size(), " lists for ", classes, " classes"));
  }
  for (std::size_t k = 0; k < lists->size(); ++k) {
    auto q = checkedKnots(std::move((*lists)[k]), absl::StrCat(kKey, "[", k, "]"), yaml_path, true);
    if (!q.ok()) return q.status();
    out.push_back(std::move(*q));
  }
  return out;
}

// The threshold, the validation share it was set to flag (bundles before session 27 were all set
// to the default) and the rule that combines the signals (before session 23: the largest share).
absl::Status readThreshold(const YAML::Node& node, const std::string& yaml_path, NoveltyModel& m) {
  auto threshold = required<double>(node, "threshold", yaml_path);
  if (!threshold.ok()) return threshold.status();
  if (!(std::isfinite(*threshold) && *threshold > 0))
    return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": novelty.threshold must be > 0"));
  m.threshold = *threshold;
  if (node["false_alarm"]) {
    auto share = required<double>(node, "false_alarm", yaml_path);
    if (!share.ok()) return share.status();
    if (!(*share > 0 && *share < 1)) {
      return absl::InvalidArgumentError(
          absl::StrCat(yaml_path, ": novelty.false_alarm must lie in (0, 1), got ", *share));
    }
    m.false_alarm = *share;
  }
  if (node["combine"]) {
    auto rule = required<std::string>(node, "combine", yaml_path);
    if (!rule.ok()) return rule.status();
    if (*rule != "fisher" && *rule != "largest") {
      return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": novelty.combine is '", *rule,
                                                     "'; expected 'fisher' or 'largest'"));
    }
    m.combination =
        *rule == "fisher" ? NoveltyCombination::kFisher : NoveltyCombination::kLargestShare;
  }
  return absl::OkStatus();
}

}  // namespace

absl::StatusOr<NoveltyModel> readNovelty(const YAML::Node& node, const std::string& directory,
                                         const std::string& yaml_path, int channels, int samples,
                                         int classes) {
  NoveltyModel m;
  if (auto s = readThreshold(node, yaml_path, m); !s.ok()) return s;
  const auto quantiles = [&](const char* key) -> absl::StatusOr<ScoreQuantiles> {
    auto knots = required<std::vector<double>>(node, key, yaml_path);
    if (!knots.ok()) return knots.status();
    return checkedKnots(std::move(*knots), key, yaml_path, false);
  };
  auto entropy = quantiles("entropy_quantiles");
  if (!entropy.ok()) return entropy.status();
  m.entropy = std::move(*entropy);
  if (node["statistic_quantiles"]) {
    auto statistic = quantiles("statistic_quantiles");
    if (!statistic.ok()) return statistic.status();
    m.statistic_scores = std::move(*statistic);
  }
  // A file named by `key`, inside the bundle (no path of its own); none without the key.
  const auto bundleFile = [&](const char* key) -> absl::StatusOr<std::optional<std::string>> {
    if (!node[key]) return std::nullopt;
    auto file = required<std::string>(node, key, yaml_path);
    if (!file.ok()) return file.status();
    if (fs::path(*file).filename().string() != *file) {
      return absl::InvalidArgumentError(
          absl::StrCat(yaml_path, ": novelty.", key, " must name a file in the bundle"));
    }
    return (fs::path(directory) / *file).string();
  };
  // One signal: its model from the file `file_key` names, read by `load`, and its validation
  // quantiles; nothing without the key.
  const auto signal = [&](const char* file_key, const char* quantile_key, auto load, auto& model,
                          ScoreQuantiles& scores) -> absl::Status {
    auto file = bundleFile(file_key);
    if (!file.ok() || !*file) return file.status();
    auto loaded = load(**file);
    if (!loaded.ok()) return loaded.status();
    model = std::move(*loaded);
    auto q = quantiles(quantile_key);
    if (!q.ok()) return q.status();
    scores = std::move(*q);
    return absl::OkStatus();
  };
  const auto terrain = [&](const std::string& f) {
    return TerrainDensity::load(f, channels, samples);
  };
  const auto waveform = [&](const std::string& f) {
    return WaveformModel::load(f, channels, samples);
  };
  if (auto s = signal("density_file", "density_quantiles", terrain, m.density, m.density_scores);
      !s.ok())
    return s;
  if (auto s = signal("feature_density_file", "feature_quantiles", FeatureDensity::load,
                      m.feature_density, m.feature_scores);
      !s.ok())
    return s;
  if (auto s =
          signal("waveform_file", "waveform_quantiles", waveform, m.waveform, m.waveform_scores);
      !s.ok())
    return s;
  auto per_class = readClassQuantiles(node, yaml_path, classes);
  if (!per_class.ok()) return per_class.status();
  m.waveform_class_scores = std::move(*per_class);
  return m;
}

absl::Status writeNovelty(YAML::Emitter& y, const NoveltyModel& n, const std::string& directory) {
  y << YAML::Key << "novelty" << YAML::Value << YAML::BeginMap;
  y << YAML::Key << "threshold" << YAML::Value << n.threshold;
  y << YAML::Key << "false_alarm" << YAML::Value << n.false_alarm;
  y << YAML::Key << "combine" << YAML::Value
    << (n.combination == NoveltyCombination::kFisher ? "fisher" : "largest");
  y << YAML::Key << "entropy_quantiles" << YAML::Value << YAML::Flow << n.entropy.knots();
  if (!n.statistic_scores.empty()) {
    y << YAML::Key << "statistic_quantiles" << YAML::Value << YAML::Flow
      << n.statistic_scores.knots();
  }
  // Each signal the model has: its quantiles and file in bundle.yaml, the file beside it (the
  // first failed save is returned).
  absl::Status saved;
  const auto signal = [&](const auto& model, const ScoreQuantiles& scores, const char* quantile_key,
                          const char* file_key, const char* file) {
    if (!model) return;
    y << YAML::Key << quantile_key << YAML::Value << YAML::Flow << scores.knots();
    y << YAML::Key << file_key << YAML::Value << file;
    if (saved.ok()) saved = model->save((fs::path(directory) / file).string());
  };
  signal(n.density, n.density_scores, "density_quantiles", "density_file", kDensityFile);
  signal(n.feature_density, n.feature_scores, "feature_quantiles", "feature_density_file",
         kFeatureDensityFile);
  signal(n.waveform, n.waveform_scores, "waveform_quantiles", "waveform_file", kWaveformFile);
  if (n.waveform && !n.waveform_class_scores.empty()) {
    y << YAML::Key << "waveform_class_quantiles" << YAML::Value << YAML::BeginSeq;
    for (const auto& q : n.waveform_class_scores) y << YAML::Flow << q.knots();
    y << YAML::EndSeq;
  }
  y << YAML::EndMap;
  return saved;
}

}  // namespace regolith::classifier
