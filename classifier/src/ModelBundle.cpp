#include "regolith/classifier/ModelBundle.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "NoveltyYaml.h"
#include "ProvenanceYaml.h"
#include "YamlFields.h"
#include "absl/strings/str_cat.h"

namespace regolith::classifier {
namespace fs = std::filesystem;
namespace {

constexpr const char* kBundleFile = "bundle.yaml";
constexpr const char* kWeightsFile = "weights.pt";

// bundle.yaml parsed, at the supported format version.
absl::StatusOr<YAML::Node> loadBundleYaml(const std::string& yaml_path) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(yaml_path);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": ", e.what()));
  }
  auto version = required<int>(root, "format_version", yaml_path);
  if (!version.ok()) return version.status();
  if (*version != kBundleFormatVersion) {
    return absl::FailedPreconditionError(absl::StrCat(
        yaml_path, ": format_version ", *version, " is not the supported ", kBundleFormatVersion));
  }
  return root;
}

// The `idle` section: speed channels among the inputs, a finite threshold, a positive time.
absl::StatusOr<IdleTrimming> readIdle(const YAML::Node& idle,
                                      const std::vector<std::string>& input_channels,
                                      const std::string& yaml_path) {
  IdleTrimming rule;
  auto speeds = required<std::vector<std::string>>(idle, "speed_channels", yaml_path);
  if (!speeds.ok()) return speeds.status();
  auto threshold = required<double>(idle, "threshold", yaml_path);
  if (!threshold.ok()) return threshold.status();
  auto min_seconds = required<double>(idle, "min_seconds", yaml_path);
  if (!min_seconds.ok()) return min_seconds.status();
  rule.speed_channels = std::move(*speeds);
  rule.threshold = *threshold;
  rule.min_seconds = *min_seconds;
  for (const auto& c : rule.speed_channels) {
    if (std::find(input_channels.begin(), input_channels.end(), c) == input_channels.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(yaml_path, ": idle.speed_channels: '", c, "' is not an input channel"));
    }
  }
  if (!(std::isfinite(rule.threshold) && rule.threshold >= 0) ||
      !(std::isfinite(rule.min_seconds) && rule.min_seconds > 0)) {
    return absl::InvalidArgumentError(
        absl::StrCat(yaml_path, ": idle.threshold must be finite and >= 0, idle.min_seconds > 0"));
  }
  return rule;
}

// Normaliser sizes match the channels; two classes at least; rate and windows positive.
absl::Status checkShape(const BundleInfo& info, std::size_t means, std::size_t stddevs,
                        const std::string& yaml_path) {
  if (means != info.input_channels.size() || stddevs != info.input_channels.size()) {
    return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": normalizer has ", means,
                                                   " channels, input_channels has ",
                                                   info.input_channels.size()));
  }
  if (info.class_names.size() < 2) {
    return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": needs at least 2 class_names"));
  }
  if (info.sample_rate_hz <= 0 || info.windows.window_samples <= 0 || info.windows.stride <= 0 ||
      info.windows.step_samples <= 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        yaml_path, ": sample_rate_hz, window_samples, step_samples and stride must be > 0"));
  }
  return absl::OkStatus();
}

// The classes a split was cut over hold the model's own (and those it left out).
absl::Status checkSplitClasses(const BundleInfo& info, const std::string& yaml_path) {
  const auto& split = info.provenance.split_classes;
  if (split.empty()) return absl::OkStatus();  // the split was cut over the model's classes
  for (const auto& c : info.class_names) {
    if (std::find(split.begin(), split.end(), c) == split.end()) {
      return absl::InvalidArgumentError(
          absl::StrCat(yaml_path, ": provenance.split.classes lacks the model's class '", c, "'"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

ModelBundle::ModelBundle(BundleInfo info, TerrainClassifier classifier)
    : info_(std::move(info)), classifier_(std::move(classifier)) {}

absl::Status ModelBundle::save(const std::string& directory) const {
  std::error_code ec;
  fs::create_directories(directory, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(directory, ": ", ec.message()));
  YAML::Emitter y;
  y << YAML::BeginMap;
  y << YAML::Key << "format_version" << YAML::Value << kBundleFormatVersion;
  y << YAML::Key << "model_id" << YAML::Value << info_.model_id;
  y << YAML::Key << "model" << YAML::Value;
  writeModelSpec(y, info_.spec);
  y << YAML::Key << "class_names" << YAML::Value << YAML::Flow << info_.class_names;
  y << YAML::Key << "input_channels" << YAML::Value << YAML::Flow << info_.input_channels;
  y << YAML::Key << "sample_rate_hz" << YAML::Value << info_.sample_rate_hz;
  y << YAML::Key << "window_samples" << YAML::Value << info_.windows.window_samples;
  y << YAML::Key << "step_samples" << YAML::Value << info_.windows.step_samples;
  y << YAML::Key << "stride" << YAML::Value << info_.windows.stride;
  y << YAML::Key << "normalizer" << YAML::Value << YAML::BeginMap;
  y << YAML::Key << "mean" << YAML::Value << YAML::Flow << info_.normalizer.mean();
  y << YAML::Key << "stddev" << YAML::Value << YAML::Flow << info_.normalizer.stddev();
  y << YAML::EndMap;
  y << YAML::Key << "provenance" << YAML::Value;
  writeProvenance(y, info_.provenance);
  if (!info_.idle.speed_channels.empty()) {
    y << YAML::Key << "idle" << YAML::Value << YAML::BeginMap;
    y << YAML::Key << "speed_channels" << YAML::Value << YAML::Flow << info_.idle.speed_channels;
    y << YAML::Key << "threshold" << YAML::Value << info_.idle.threshold;
    y << YAML::Key << "min_seconds" << YAML::Value << info_.idle.min_seconds;
    y << YAML::EndMap;
  }
  if (info_.novelty) {
    if (auto s = writeNovelty(y, *info_.novelty, directory); !s.ok()) return s;
  }
  y << YAML::EndMap;
  const auto yaml_path = (fs::path(directory) / kBundleFile).string();
  std::ofstream out(yaml_path);
  out << y.c_str() << '\n';
  if (!out) return absl::DataLossError(absl::StrCat(yaml_path, ": write failed"));
  return classifier_.save((fs::path(directory) / kWeightsFile).string());
}

absl::StatusOr<BundleInfo> ModelBundle::readInfo(const std::string& directory) {
  const auto yaml_path = (fs::path(directory) / kBundleFile).string();
  const auto weights_path = (fs::path(directory) / kWeightsFile).string();
  for (const auto& p : {yaml_path, weights_path}) {
    if (!fs::is_regular_file(p)) {
      return absl::FailedPreconditionError(
          absl::StrCat("model bundle ", directory, ": missing ", p));
    }
  }
  auto loaded = loadBundleYaml(yaml_path);
  if (!loaded.ok()) return loaded.status();
  const YAML::Node& root = *loaded;
  BundleInfo info;
  if (!root["model"] || !root["model"].IsMap()) {
    return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": missing key 'model'"));
  }
  auto spec = readModelSpec(root["model"], yaml_path);
  if (!spec.ok()) return spec.status();
  info.spec = *spec;
  // Reads keys in order; the first failure wins and names the file and key.
  absl::Status status;
  const auto read = [&](auto& dst, const YAML::Node& node, const char* key) {
    if (!status.ok()) return;
    auto v = required<std::decay_t<decltype(dst)>>(node, key, yaml_path);
    if (v.ok())
      dst = std::move(*v);
    else
      status = v.status();
  };
  std::vector<float> mean, stddev;
  read(info.model_id, root, "model_id");
  read(info.class_names, root, "class_names");
  read(info.input_channels, root, "input_channels");
  read(info.sample_rate_hz, root, "sample_rate_hz");
  read(info.windows.window_samples, root, "window_samples");
  read(info.windows.step_samples, root, "step_samples");
  if (root["stride"]) read(info.windows.stride, root, "stride");
  read(mean, root["normalizer"], "mean");
  read(stddev, root["normalizer"], "stddev");
  if (root["provenance"]) {
    auto provenance = readProvenance(root["provenance"], yaml_path);
    if (!provenance.ok()) return provenance.status();
    info.provenance = std::move(*provenance);
    if (auto s = checkSplitClasses(info, yaml_path); !s.ok()) return s;
  } else if (root["metrics"]) {  // bundles before the typed record: a flat map of figures
    std::map<std::string, double> figures;
    read(figures, root, "metrics");
    info.provenance = Provenance::fromFigures(figures);
  }
  if (root["novelty_threshold_nats"]) {  // bundles before the terrain density
    double threshold = 0;
    read(threshold, root, "novelty_threshold_nats");
    if (status.ok() && !(std::isfinite(threshold) && threshold >= 0)) {
      return absl::InvalidArgumentError(
          absl::StrCat(yaml_path, ": novelty_threshold_nats must be a finite value >= 0"));
    }
    info.novelty = NoveltyModel::entropyOnly(threshold);
  }
  if (!status.ok()) return status;
  const auto channels = static_cast<int>(info.input_channels.size());
  const auto classes = static_cast<int>(info.class_names.size());
  if (auto s = checkShape(info, mean.size(), stddev.size(), yaml_path); !s.ok()) return s;
  info.normalizer = Normalizer(std::move(mean), std::move(stddev));
  if (const YAML::Node idle = root["idle"]) {
    auto rule = readIdle(idle, info.input_channels, yaml_path);
    if (!rule.ok()) return rule.status();
    info.idle = std::move(*rule);
  }
  if (root["novelty"]) {
    auto novelty = readNovelty(root["novelty"], directory, yaml_path, channels,
                               info.windows.window_samples, classes);
    if (!novelty.ok()) return novelty.status();
    info.novelty = std::move(*novelty);
  }
  if (auto s = validateModelSpec(info.spec, channels, info.windows.window_samples, classes);
      !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(yaml_path, ": model: ", s.message()));
  }
  return info;
}

telemetry::IdleRule BundleInfo::idleRule() const {
  telemetry::IdleRule rule;
  for (const auto& c : idle.speed_channels) {
    rule.speed_rows.push_back(static_cast<int>(
        std::find(input_channels.begin(), input_channels.end(), c) - input_channels.begin()));
  }
  rule.threshold = idle.threshold;
  rule.min_frames = telemetry::IdleRule::framesFor(idle.min_seconds, sample_rate_hz);
  return rule;
}

absl::StatusOr<ModelBundle> ModelBundle::load(const std::string& directory) {
  auto info = readInfo(directory);
  if (!info.ok()) return info.status();
  auto classifier = TerrainClassifier::load(
      (fs::path(directory) / kWeightsFile).string(), info->spec,
      static_cast<int>(info->input_channels.size()), info->windows.window_samples,
      static_cast<int>(info->class_names.size()));
  if (!classifier.ok()) return classifier.status();
  // The feature density must be over what this network's head reads.
  if (info->novelty && info->novelty->feature_density &&
      info->novelty->feature_density->dims() != classifier->featureCount()) {
    return absl::InvalidArgumentError(
        absl::StrCat("model bundle ", directory, ": ", kFeatureDensityFile, " has ",
                     info->novelty->feature_density->dims(), " features, the network ",
                     classifier->featureCount()));
  }
  return ModelBundle(std::move(*info), std::move(*classifier));
}

absl::StatusOr<Prediction> ModelBundle::predictRaw(const float* raw_windows, int count) const {
  const int c = classifier_.channels(), w = classifier_.windowSamples();
  std::vector<float> data(raw_windows, raw_windows + static_cast<std::size_t>(count) * c * w);
  for (int i = 0; i < count; ++i)
    info_.normalizer.apply(data.data() + static_cast<std::size_t>(i) * c * w, c, w);
  return predict(data.data(), count);
}

absl::StatusOr<Prediction> ModelBundle::predict(const float* windows, int count) const {
  auto prediction = classifier_.predict(windows, count, info_.spec.mc_samples);
  if (!prediction.ok()) return prediction;
  if (auto s = annotateNovelty(*prediction, windows, count); !s.ok()) return s;
  return prediction;
}

absl::Status ModelBundle::annotateNovelty(Prediction& prediction, const float* windows,
                                          int count) const {
  if (!info_.novelty) return absl::OkStatus();
  std::optional<FeatureMatrix> features;
  if (info_.novelty->feature_density) {
    auto f = classifier_.features(windows, count);
    if (!f.ok()) return f.status();
    features = std::move(*f);
  }
  info_.novelty->annotate(prediction, windows, count, features ? &*features : nullptr);
  return absl::OkStatus();
}

absl::Status ModelBundle::setInferencePrecision(const std::string& precision) {
  if (auto s = classifier_.setInferencePrecision(precision); !s.ok()) return s;
  info_.spec.inference_precision = precision;
  return absl::OkStatus();
}

absl::Status ModelBundle::setNoveltyFalseAlarm(double share) {
  if (!info_.novelty) {
    return absl::FailedPreconditionError(
        "this bundle has no novelty model: it flags nothing, at any share");
  }
  return info_.novelty->setFalseAlarm(share);
}

}  // namespace regolith::classifier
