#include "regolith/classifier/Evaluation.h"

#include <algorithm>
#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/Novelty.h"
#include "regolith/classifier/Training.h"

namespace regolith::classifier {
namespace {

// One part of a split: its windows and where each comes from.
struct Part {
  const TrainingData* from;
  const WindowBatch* windows;
  const std::vector<WindowRef>* refs;
};

Part partOf(const TrainingData& d, SplitPart part) {
  const auto& p = d.parts;
  switch (part) {
    case SplitPart::kTrain:
      return {&d, &p.train, &p.train_windows};
    case SplitPart::kValidation:
      return {&d, &p.validation, &p.validation_windows};
    default:
      return {&d, &p.test, &p.test_windows};
  }
}

// One window to predict: from the model's own split or from the dataset's.
struct Pick {
  Part part;
  int index;  // in part.windows

  std::int32_t label() const { return part.windows->labels[static_cast<std::size_t>(index)]; }
  const std::string& className() const {
    return part.from->dataset.class_names[static_cast<std::size_t>(label())];
  }
};

// The log a window comes from (segments of one log share it).
const std::string& logOf(const Pick& pick) {
  const auto& w = (*pick.part.refs)[static_cast<std::size_t>(pick.index)];
  return pick.part.from->dataset.recordings[w.recording].log();
}

// The windows to predict: `part` of the split over the model's classes (`own`, when the
// dataset has others), then the other classes' windows of the dataset's same part. With
// `unseen_from_untrained_logs` the windows of classes the model lacks join them from the other
// parts too, where they come from a log that gave the model no training window; every part is
// then read in the split's order (train, validation, test), which keeps the published
// --novel-split recording figures reproducible (a new order redraws the MC passes).
std::vector<Pick> picksOf(const TrainingData& loaded, const std::optional<TrainingData>& own,
                          const std::vector<std::string>& split_classes,
                          const std::vector<std::string>& model_classes, SplitPart part,
                          bool unseen_from_untrained_logs) {
  const auto in = [](const std::vector<std::string>& names, const std::string& name) {
    return std::find(names.begin(), names.end(), name) != names.end();
  };
  const TrainingData& model_split = own ? *own : loaded;
  std::set<std::string> trained_logs;
  const Part train = partOf(model_split, SplitPart::kTrain);
  for (int i = 0; unseen_from_untrained_logs && i < train.windows->count; ++i)
    trained_logs.insert(logOf({train, i}));
  std::vector<Pick> picks;
  for (const SplitPart p : {SplitPart::kTrain, SplitPart::kValidation, SplitPart::kTest}) {
    if (p != part && !unseen_from_untrained_logs) continue;
    // From the other parts: only unseen windows of logs the model never trained on.
    const auto wanted = [&](const Pick& pick) {
      return p == part ||
             (!in(model_classes, pick.className()) && trained_logs.count(logOf(pick)) == 0);
    };
    const Part split_part = partOf(model_split, p);
    for (int i = 0; i < split_part.windows->count; ++i) {
      if (const Pick pick{split_part, i}; wanted(pick)) picks.push_back(pick);
    }
    const Part other_part = partOf(loaded, p);
    for (int i = 0; own && i < other_part.windows->count; ++i) {
      if (const Pick pick{other_part, i}; !in(split_classes, pick.className()) && wanted(pick))
        picks.push_back(pick);
    }
  }
  return picks;
}

WindowOrigin originOf(const Pick& pick, Eigen::Index span) {
  const auto& w = (*pick.part.refs)[static_cast<std::size_t>(pick.index)];
  const auto& rec = pick.part.from->dataset.recordings[w.recording];
  return {rec.name, rec.time_ns[static_cast<std::size_t>(w.start)],
          rec.time_ns[static_cast<std::size_t>(w.start + span - 1)]};
}

WindowBatch gather(const std::vector<Pick>& picks, const WindowBatch& like) {
  WindowBatch batch;
  batch.count = static_cast<int>(picks.size());
  batch.channels = like.channels, batch.window = like.window;
  const std::size_t stride = static_cast<std::size_t>(batch.channels) * batch.window;
  batch.data.resize(stride * picks.size());
  for (std::size_t k = 0; k < picks.size(); ++k) {
    const float* src = picks[k].part.windows->window_data(picks[k].index);
    std::copy(src, src + stride, batch.data.begin() + static_cast<std::ptrdiff_t>(k * stride));
  }
  return batch;
}

// The classes the model's split was cut over: its own, and any its training part lacked.
const std::vector<std::string>& splitClasses(const BundleInfo& info) {
  const auto& left_out_too = info.provenance.split_classes;
  return left_out_too.empty() ? info.class_names : left_out_too;
}

// Every class of the model and of its split must be in the dataset, at the model's rate.
absl::Status checkContract(const BundleInfo& info, const TrainingData& d,
                           const std::string& model_dir) {
  const auto& names = d.dataset.class_names;
  for (const auto& c : info.class_names) {
    if (std::find(names.begin(), names.end(), c) == names.end()) {
      return absl::FailedPreconditionError(
          absl::StrCat("the model's class '", c, "' is not in the dataset (", model_dir, ")"));
    }
  }
  for (const auto& c : splitClasses(info)) {
    if (std::find(names.begin(), names.end(), c) == names.end()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the model's split was cut over class '", c,
          "' too, which is not in the dataset, so its test part cannot be re-created (", model_dir,
          ")"));
    }
  }
  if (std::abs(d.spec.rate_hz - info.sample_rate_hz) > 1e-9) {
    return absl::FailedPreconditionError(absl::StrCat("the dataset's rate ", d.spec.rate_hz,
                                                      " Hz differs from the model's ",
                                                      info.sample_rate_hz, " Hz"));
  }
  return absl::OkStatus();
}

std::vector<float> asVector(const Eigen::VectorXf& v) {
  return std::vector<float>(v.data(), v.data() + v.size());
}

// EvalOptions::vectors: the network's features and the terrain signature of every window.
absl::Status addVectors(const ModelBundle& bundle, const WindowBatch& batch, EvalResult& result) {
  auto features = bundle.classifier().features(batch.data.data(), batch.count);
  if (!features.ok()) return features.status();
  result.features = std::move(*features);
  const int width = batch.channels * kSignaturePerChannel;
  result.signatures.resize(batch.count, width);
  std::vector<double> signature(static_cast<std::size_t>(width));
  for (int i = 0; i < batch.count; ++i) {
    windowSignature(batch.window_data(i), batch.channels, batch.window, signature.data());
    for (int j = 0; j < width; ++j) result.signatures(i, j) = static_cast<float>(signature[j]);
  }
  result.signature_names = signatureNames(bundle.info().input_channels);
  return absl::OkStatus();
}

}  // namespace

double flaggedShare(const Eigen::VectorXf& novelty, const std::vector<bool>& among, bool value) {
  int rows = 0, flagged = 0;
  for (std::size_t k = 0; k < among.size(); ++k) {
    if (among[k] != value) continue;
    ++rows;
    flagged += isNovel(novelty[static_cast<Eigen::Index>(k)]);
  }
  return rows > 0 ? static_cast<double>(flagged) / rows : 0.0;
}

double flaggedShare(const Eigen::VectorXf& novelty) {
  return flaggedShare(novelty, std::vector<bool>(static_cast<std::size_t>(novelty.size()), true),
                      true);
}

UnseenTerrain scoreUnseen(const Prediction& p, const std::vector<bool>& unseen,
                          std::vector<std::string> classes) {
  UnseenTerrain u;
  u.classes = std::move(classes);
  u.windows = static_cast<int>(std::count(unseen.begin(), unseen.end(), true));
  u.auroc_entropy = auroc(asVector(p.predictive_entropy), unseen);
  u.auroc_mutual_information = auroc(asVector(p.mutual_information), unseen);
  const auto& ns = p.novelty_score;
  if (ns.size() > 0) {
    u.auroc_novelty = auroc(asVector(ns), unseen);
    u.flagged_share = flaggedShare(ns, unseen, true);
  }
  return u;
}

namespace {

// The bundle, in the arithmetic the options ask for.
absl::StatusOr<ModelBundle> loadAsAsked(const std::string& model_dir, const EvalOptions& options) {
  auto bundle = ModelBundle::load(model_dir);
  if (!bundle.ok()) return bundle.status();
  if (!options.inference_precision.empty()) {
    if (auto s = bundle->setInferencePrecision(options.inference_precision); !s.ok()) return s;
  }
  return bundle;
}

// Whether the share can only be set after recomputing the statistic's quantiles: a bundle
// written before session 27 keeps its threshold but not them. (An entropy-only model, older
// still, scores 0 below its threshold, so it has nothing to recompute them from.)
bool needsStatisticQuantiles(const ModelBundle& bundle) {
  const auto& novelty = bundle.info().novelty;
  return novelty && novelty->statistic_scores.empty() && !novelty->entropyThresholdNats();
}

// The statistic's quantiles of such a bundle, from the known windows of the model's own
// validation part (where training set the threshold), scored afresh: the threshold then lands
// near training's rather than on it (other MC passes). Returns how many windows that took.
absl::StatusOr<int> recomputeStatisticQuantiles(ModelBundle& bundle,
                                                const TrainingData& model_split) {
  const auto& classes = bundle.info().class_names;
  const Part validation = partOf(model_split, SplitPart::kValidation);
  std::vector<Pick> known;
  for (int i = 0; i < validation.windows->count; ++i) {
    const Pick pick{validation, i};
    if (std::find(classes.begin(), classes.end(), pick.className()) != classes.end())
      known.push_back(pick);
  }
  if (known.empty()) {
    return absl::FailedPreconditionError(
        "--novelty-false-alarm: this bundle keeps no quantiles of its validation statistic, and "
        "the split's validation part holds no window of its classes to recompute them from");
  }
  const auto batch = gather(known, *validation.windows);
  auto prediction = bundle.predict(batch.data.data(), batch.count);
  if (!prediction.ok()) return prediction.status();
  auto& novelty = *bundle.mutableInfo().novelty;
  // The score is the statistic over the threshold.
  std::vector<double> statistic(static_cast<std::size_t>(batch.count));
  for (int i = 0; i < batch.count; ++i)
    statistic[static_cast<std::size_t>(i)] = prediction->novelty_score[i] * novelty.threshold;
  novelty.statistic_scores = ScoreQuantiles::of(std::move(statistic));
  return batch.count;
}

// For such a bundle, after `prediction` of `batch` (so its MC passes are a plain eval's): the
// quantiles recomputed, the share set, and the prediction's novelty scores moved to it. Returns
// how many validation windows the quantiles came from.
absl::StatusOr<int> setShareAfterPrediction(ModelBundle& bundle, double share,
                                            const TrainingData& model_split, Prediction& prediction,
                                            const WindowBatch& batch) {
  auto from = recomputeStatisticQuantiles(bundle, model_split);
  if (!from.ok()) return from.status();
  if (auto s = bundle.setNoveltyFalseAlarm(share); !s.ok()) return s;
  if (auto s = bundle.annotateNovelty(prediction, batch.data.data(), batch.count); !s.ok())
    return s;
  return *from;
}

// EvalOptions::novelty_false_alarm set on `bundle` now, where it keeps the statistic's
// quantiles; false when it must wait for the part's prediction (setShareAfterPrediction), so
// that its MC passes are a plain eval's and only the novelty scores move.
absl::StatusOr<bool> setShareBeforePrediction(ModelBundle& bundle, const std::string& model_dir,
                                              double share) {
  if (share <= 0) return false;
  if (!needsStatisticQuantiles(bundle)) {
    if (auto s = bundle.setNoveltyFalseAlarm(share); !s.ok()) return s;
    return false;
  }
  if (bundle.info().provenance.retrained_on_validation) {
    // Its network trained on the validation part: quantiles recomputed there would be too low.
    return absl::FailedPreconditionError(
        absl::StrCat(model_dir,
                     ": --novelty-false-alarm needs the novelty statistic's validation quantiles, "
                     "which this bundle lacks, and its network was retrained on the validation "
                     "part, so they cannot be recomputed; train it with --novelty-false-alarm ",
                     share));
  }
  return true;
}

// With other classes in the dataset its split differs from the model's (other strata, other
// recordings), so the part comes from the split over the model's own classes (and those its
// split left out) — the one it was trained on, so its test part holds no training window — and
// the other classes' windows from this dataset's same part (never trained on, whatever the
// split). None when the dataset holds the split's classes alone.
absl::StatusOr<std::optional<TrainingData>> modelsOwnSplit(const std::string& data,
                                                           const std::string& root,
                                                           const SplitOptions& split,
                                                           const BundleInfo& info,
                                                           const TrainingData& loaded) {
  const auto& split_classes = splitClasses(info);
  if (split_classes == loaded.dataset.class_names) return std::optional<TrainingData>();
  auto d = loadTrainingData(data, root, "", &info.input_channels, info.windows, split,
                            info.normalizer, &split_classes);
  if (!d.ok()) return d.status();
  return std::optional<TrainingData>(std::move(*d));
}

}  // namespace

absl::StatusOr<EvalResult> evaluateBundle(const std::string& model_dir, const std::string& data,
                                          const std::string& root, const SplitOptions& split,
                                          const EvalOptions& options) {
  auto bundle = loadAsAsked(model_dir, options);
  if (!bundle.ok()) return bundle.status();
  const auto& info = bundle->info();
  auto loaded =
      loadTrainingData(data, root, "", &info.input_channels, info.windows, split, info.normalizer);
  if (!loaded.ok()) return loaded.status();
  if (auto s = checkContract(info, *loaded, model_dir); !s.ok()) return s;
  const auto known = [&](const std::string& name) {
    return std::find(info.class_names.begin(), info.class_names.end(), name) !=
           info.class_names.end();
  };
  const auto& split_classes = splitClasses(info);
  std::vector<std::string> unseen_classes;
  for (const auto& name : loaded->dataset.class_names)
    if (!known(name)) unseen_classes.push_back(name);
  auto own_split = modelsOwnSplit(data, root, split, info, *loaded);
  if (!own_split.ok()) return own_split.status();
  const std::optional<TrainingData>& own = *own_split;
  auto share_after = setShareBeforePrediction(*bundle, model_dir, options.novelty_false_alarm);
  if (!share_after.ok()) return share_after.status();
  const auto picks = picksOf(*loaded, own, split_classes, info.class_names, options.part,
                             options.unseen_from_untrained_logs);
  const auto batch = gather(picks, *partOf(own ? *own : *loaded, options.part).windows);
  auto prediction = bundle->predict(batch.data.data(), batch.count);
  if (!prediction.ok()) return prediction.status();
  int novelty_recomputed_from = 0;
  if (*share_after) {
    auto from = setShareAfterPrediction(*bundle, options.novelty_false_alarm, own ? *own : *loaded,
                                        *prediction, batch);
    if (!from.ok()) return from.status();
    novelty_recomputed_from = *from;
  }

  EvalResult result;
  result.part = options.part;
  result.part_trained_on =
      options.part == SplitPart::kTrain ||
      (options.part == SplitPart::kValidation && info.provenance.retrained_on_validation);
  if (options.vectors) {
    if (auto s = addVectors(*bundle, batch, result); !s.ok()) return s;
  }
  result.class_names = info.class_names;
  result.inference_precision = bundle->classifier().inferencePrecision();
  std::vector<int> known_rows;
  std::vector<bool> unseen_flags;
  const auto span = info.windows.span();
  for (std::size_t k = 0; k < picks.size(); ++k) {
    const auto& name = picks[k].className();
    result.labels.push_back(name);
    unseen_flags.push_back(!known(name));
    if (known(name)) {
      known_rows.push_back(static_cast<int>(k));
      result.windows.labels.push_back(
          static_cast<int>(std::find(info.class_names.begin(), info.class_names.end(), name) -
                           info.class_names.begin()));
    }
    result.origins.push_back(originOf(picks[k], span));
  }
  if (known_rows.empty()) {
    return absl::FailedPreconditionError(absl::StrCat(
        "the ", splitPartName(options.part), " part holds no window of the model's classes"));
  }
  result.windows.prediction = selectWindows(*prediction, known_rows);
  if (prediction->novelty_score.size() > 0)
    result.known_flagged_share = flaggedShare(prediction->novelty_score, unseen_flags, false);
  if (info.novelty) result.novelty_false_alarm = info.novelty->false_alarm;
  result.novelty_quantiles_recomputed_from = novelty_recomputed_from;
  result.metrics = computeMetrics(result.windows.prediction, result.windows.labels,
                                  static_cast<int>(info.class_names.size()));
  if (known_rows.size() < unseen_flags.size()) {
    result.unseen = scoreUnseen(*prediction, unseen_flags, std::move(unseen_classes));
  }
  result.all = std::move(*prediction);
  return result;
}

}  // namespace regolith::classifier
