#include "regolith/classifier/Provenance.h"

#include <yaml-cpp/yaml.h>

#include <ctime>
#include <type_traits>

#include "ProvenanceYaml.h"
#include "absl/strings/str_cat.h"

namespace regolith::classifier {
namespace {

// Every field once: its YAML section and key, and its name among the flat figures (nullptr:
// not a number). The writer, the reader and both figure conversions walk this one table.
template <typename P, typename Visit>
void forEachField(P& p, Visit&& v) {
  v("", "created_by", nullptr, p.created_by);
  v("", "created_utc", nullptr, p.created_utc);
  v("", "dataset", nullptr, p.dataset);
  v("", "input_set", nullptr, p.input_set);
  v("split", "by", "split_by_recording", p.split.by);
  v("split", "block_seconds", "split_block_seconds", p.split.block_seconds);
  v("split", "test_fraction", "split_test_fraction", p.split.test_fraction);
  v("split", "validation_fraction", "split_validation_fraction", p.split.validation_fraction);
  v("split", "folds", "split_folds", p.split.folds);
  v("split", "fold", "split_fold", p.split.fold);
  v("split", "seed", "split_seed", p.split.seed);
  v("split", "classes", nullptr, p.split_classes);
  v("windows", "train", "train_windows", p.train_windows);
  v("windows", "validation", "validation_windows", p.validation_windows);
  v("windows", "test", "test_windows", p.test_windows);
  v("windows", "retrained_on_validation", "retrained_on_validation", p.retrained_on_validation);
  v("training", "epochs", "train_epochs", p.training.epochs);
  v("training", "batch_size", "train_batch_size", p.training.batch_size);
  v("training", "learning_rate", "train_learning_rate", p.training.learning_rate);
  v("training", "cosine_schedule", "train_cosine_lr", p.training.cosine_schedule);
  v("training", "schedule_epochs", "train_schedule_epochs", p.training.schedule_epochs);
  v("training", "member_epochs", nullptr, p.training.member_epochs);
  v("training", "patience", "train_patience", p.training.patience);
  v("training", "keep_best_epoch", "train_keep_best_epoch", p.training.keep_best_epoch);
  v("training", "best_epoch_window", "train_best_epoch_window", p.training.best_epoch_window);
  v("training", "average_last_epochs", "train_average_last_epochs", p.training.average_last_epochs);
  v("training", "precise_batch_norm", "train_precise_batch_norm", p.training.precise_batch_norm);
  v("training", "class_weighting", "train_class_weighting", p.training.class_weighting);
  v("training", "class_weight_power", "train_class_weight_power", p.training.class_weight_power);
  v("training", "gradient_clip", "train_gradient_clip", p.training.gradient_clip);
  v("training", "fit_temperature", "train_fit_temperature", p.training.fit_temperature);
  v("training", "temperature_prior_sigma", "train_temperature_prior_sigma",
    p.training.temperature_prior_sigma);
  v("training", "augment", "train_augment", p.training.augment);
  v("training", "augment_gain", "train_augment_gain", p.training.augment_gain);
  v("training", "augment_noise", "train_augment_noise", p.training.augment_noise);
  v("training", "augment_offsets", nullptr, p.training.augment_offsets);
  v("training", "augment_offset_scale", "train_augment_offset_scale",
    p.training.augment_offset_scale);
  v("training", "member_offset_scales", nullptr, p.training.member_offset_scales);
  v("training", "seed", "train_seed", p.training.seed);
  v("training", "trainer", nullptr, p.training.trainer);
  v("training", "precision", nullptr, p.training.training_precision);
  v("outcome", "best_epoch", "best_epoch", p.best_epoch);
  v("outcome", "temperature", "temperature", p.temperature);
  v("outcome", "train_seconds", "train_seconds", p.train_seconds);
  v("outcome", "train_windows_per_s", "train_windows_per_s", p.train_windows_per_s);
  v("test", "accuracy", "test_accuracy", p.test.accuracy);
  v("test", "f1_weighted", "test_f1_weighted", p.test.f1_weighted);
  v("test", "ece_top_label", "test_ece_top_label", p.test.ece_top_label);
  v("test", "entropy_mean", "test_entropy_mean", p.test.entropy_mean);
  v("test", "mutual_info_mean", "test_mutual_info_mean", p.test.mutual_info_mean);
  v("test", "auroc_error_entropy", "test_auroc_error_entropy", p.test.auroc_error_entropy);
  v("test", "auroc_error_mutual_information", "test_auroc_error_mutual_information",
    p.test.auroc_error_mutual_information);
}

template <typename F, typename Visit>
void forEachFitField(F& f, Visit&& v) {
  v("fit", "budget_s", "fit_budget_s", f.budget_s);
  v("fit", "chose_defaults", "fit_chose_defaults", f.chose_defaults);
  v("fit", "study_runs", "fit_study_runs", f.study_runs);
}

template <typename T>
constexpr bool kIsList =
    std::is_same_v<T, std::vector<std::string>> || std::is_same_v<T, std::vector<double>> ||
    std::is_same_v<T, std::vector<int>>;

template <typename T>
constexpr bool kIsFigure = std::is_arithmetic_v<T> || std::is_same_v<T, SplitBy>;

template <typename T>
double asFigure(const T& value) {
  if constexpr (std::is_same_v<T, SplitBy>) {
    return value == SplitBy::kRecording ? 1.0 : 0.0;
  } else {
    return static_cast<double>(value);
  }
}

template <typename T>
void fromFigure(double figure, T& value) {
  if constexpr (std::is_same_v<T, SplitBy>) {
    value = figure != 0 ? SplitBy::kRecording : SplitBy::kBlocks;
  } else if constexpr (std::is_same_v<T, bool>) {
    value = figure != 0;
  } else {
    value = static_cast<T>(figure);
  }
}

// Emits the fields as maps per section (the unsectioned ones first, at the top).
class SectionWriter {
 public:
  explicit SectionWriter(YAML::Emitter& y) : y_(y) {}
  ~SectionWriter() { close(); }
  template <typename T>
  void operator()(const char* section, const char* key, const char*, const T& value) {
    if constexpr (kIsList<T>) {
      if (value.empty()) return;  // an optional list: absent rather than empty
    }
    if (section != section_) {
      close();
      if (*section) y_ << YAML::Key << section << YAML::Value << YAML::BeginMap;
      section_ = section;
    }
    y_ << YAML::Key << key << YAML::Value;
    if constexpr (std::is_same_v<T, SplitBy>) {
      y_ << splitByName(value);
    } else if constexpr (kIsList<T>) {
      y_ << YAML::Flow << value;
    } else {
      y_ << value;
    }
  }

 private:
  void close() {
    if (!section_.empty()) y_ << YAML::EndMap;
    section_.clear();
  }
  YAML::Emitter& y_;
  std::string section_;
};

// Reads the keys present (a hand-edited bundle may leave some out); the first key of the wrong
// type fails, naming the file and the key.
class SectionReader {
 public:
  SectionReader(const YAML::Node& root, const std::string& file) : root_(root), file_(file) {}
  template <typename T>
  void operator()(const char* section, const char* key, const char*, T& value) {
    if (!status.ok()) return;
    const YAML::Node node = *section ? root_[section] : root_;
    if (!node || !node.IsMap() || !node[key]) return;
    const std::string where =
        absl::StrCat(file_, ": provenance.", *section ? section : "", *section ? "." : "", key);
    try {
      if constexpr (std::is_same_v<T, SplitBy>) {
        auto by = splitByFromName(node[key].as<std::string>());
        if (!by.ok()) {
          status = absl::InvalidArgumentError(absl::StrCat(where, ": ", by.status().message()));
          return;
        }
        value = *by;
      } else {
        value = node[key].as<T>();
      }
    } catch (const YAML::Exception& e) {
      status = absl::InvalidArgumentError(absl::StrCat(where, ": ", e.what()));
    }
  }
  absl::Status status;

 private:
  const YAML::Node& root_;
  const std::string& file_;
};

}  // namespace

TestScores TestScores::of(const ClassificationMetrics& m) {
  TestScores t;
  t.windows = m.windows;
  t.accuracy = m.accuracy;
  t.f1_weighted = m.f1_weighted;
  t.ece_top_label = m.ece_top_label;
  t.entropy_mean = m.entropy_mean;
  t.mutual_info_mean = m.mutual_info_mean;
  t.auroc_error_entropy = m.auroc_error_entropy;
  t.auroc_error_mutual_information = m.auroc_error_mutual_information;
  return t;
}

std::map<std::string, double> Provenance::figures() const {
  std::map<std::string, double> out;
  const auto add = [&](const char*, const char*, const char* figure, const auto& value) {
    using T = std::decay_t<decltype(value)>;
    if constexpr (kIsFigure<T>) out[figure] = asFigure(value);
  };
  forEachField(*this, add);
  if (fit) forEachFitField(*fit, add);
  return out;
}

Provenance Provenance::fromFigures(const std::map<std::string, double>& figures) {
  Provenance p;
  const auto take = [&](const char*, const char*, const char* figure, auto& value) {
    using T = std::decay_t<decltype(value)>;
    if constexpr (kIsFigure<T>) {
      if (const auto it = figures.find(figure); it != figures.end()) fromFigure(it->second, value);
    }
  };
  forEachField(p, take);
  if (figures.count("fit_budget_s")) {
    p.fit.emplace();
    forEachFitField(*p.fit, take);
  }
  return p;
}

std::string utcNow() {
  const std::time_t now = std::time(nullptr);
  std::tm utc{};
  gmtime_r(&now, &utc);
  char text[32];
  std::strftime(text, sizeof text, "%Y-%m-%dT%H:%M:%SZ", &utc);
  return text;
}

void writeProvenance(YAML::Emitter& y, const Provenance& p) {
  y << YAML::BeginMap;
  {
    SectionWriter write(y);
    forEachField(p, write);
    if (p.fit) forEachFitField(*p.fit, write);
  }
  y << YAML::EndMap;
}

absl::StatusOr<Provenance> readProvenance(const YAML::Node& node, const std::string& file) {
  if (!node.IsMap()) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": provenance must be a map"));
  }
  Provenance p;
  p.training.trainer = "libtorch";         // bundles without the key predate the native trainer
  p.training.temperature_prior_sigma = 0;  // ... or the temperature's prior (session 21)
  SectionReader read(node, file);
  forEachField(p, read);
  if (node["fit"]) {
    p.fit.emplace();
    forEachFitField(*p.fit, read);
  }
  if (!read.status.ok()) return read.status;
  return p;
}

}  // namespace regolith::classifier
