#include "regolith/classifier/Training.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "regolith/classifier/MetricsReport.h"

namespace regolith::classifier {
namespace fs = std::filesystem;
namespace {

void printParts(std::ostream& progress, const TrainingData& d) {
  const auto& p = d.parts;
  progress << absl::StrFormat(
      "  data: %d recordings, windows train %d / validation %d / test %d (%d mixed dropped)\n",
      d.dataset.recordings.size(), p.train.count, p.validation.count, p.test.count,
      p.dropped_mixed);
  for (const auto& [name, batch] : {std::pair<const char*, const WindowBatch*>{"train", &p.train},
                                    {"validation", &p.validation},
                                    {"test", &p.test}}) {
    const auto counts = classCounts(*batch, d.dataset.class_names.size());
    progress << absl::StrFormat("    %-10s", name);
    for (std::size_t k = 0; k < counts.size(); ++k)
      progress << ' ' << d.dataset.class_names[k] << ' ' << counts[k];
    progress << '\n';
  }
  for (const auto& name : d.leftOutClasses()) {
    progress << absl::StrFormat(
        "    %s has no training window in this split, so the model leaves it out; its %d test "
        "windows are scored as unseen terrain\n",
        name, d.unseenTestWindows(name));
  }
}

EpochCallback epochPrinter(const TrainingJob& job, std::ostream& progress) {
  return [&job, &progress](const EpochReport& e, int total) {
    const int width = 20, done = width * e.epoch / total;
    const std::string member =
        job.model.uq_method == "ensemble"
            ? absl::StrFormat("member %d/%d ", e.member + 1, job.model.ensemble_members)
            : "";
    progress << absl::StrFormat(
        "  %sepoch %2d/%d [%s%s] loss %.4f  val loss %.4f  val acc %.3f  lr %.2g\n", member,
        e.epoch, total, std::string(done, '#'), std::string(width - done, '.'), e.train_loss,
        e.validation_loss, e.validation_accuracy, e.learning_rate);
    progress.flush();
  };
}

}  // namespace

absl::StatusOr<TrainingData> loadTrainingData(const std::string& data, const std::string& root,
                                              const std::string& input_set,
                                              const std::vector<std::string>* fixed_channels,
                                              const telemetry::WindowSpec& windows,
                                              const SplitOptions& split,
                                              const std::optional<Normalizer>& normalizer,
                                              const std::vector<std::string>* only_classes) {
  TrainingData d;
  auto spec = resolveDatasetSpec(data, root);
  if (!spec.ok()) return spec.status();
  d.spec = std::move(*spec);
  if (only_classes) d.spec.classes = *only_classes;
  auto dataset = loadDataset(d.spec);
  if (!dataset.ok()) return dataset.status();
  d.dataset = std::move(*dataset);
  if (fixed_channels) {
    d.channels = *fixed_channels;
  } else {
    auto channels = d.spec.inputChannels(input_set);
    if (!channels.ok()) return channels.status();
    d.channels = std::move(*channels);
  }
  DatasetOptions options;
  options.class_names = d.dataset.class_names;
  options.input_channels = d.channels;
  options.rate_hz = d.spec.rate_hz;
  options.windows = windows;
  options.split = split;
  options.fixed_normalizer = normalizer;
  auto parts = prepareDataset(d.dataset.recordings, options);
  if (!parts.ok()) return parts.status();
  d.parts = std::move(*parts);
  return d;
}

absl::StatusOr<TrainingData> loadTrainingData(const TrainingJob& job) {
  auto d = loadTrainingData(job.data, job.root, job.input_set, nullptr, job.windows, job.split,
                            std::nullopt);
  if (!d.ok()) return d.status();
  if (auto s = leaveOutUntrainedClasses(*d); !s.ok()) return s;
  return d;
}

std::vector<int> classCounts(const WindowBatch& batch, std::size_t classes) {
  std::vector<int> counts(classes, 0);
  for (auto label : batch.labels) ++counts[static_cast<std::size_t>(label)];
  return counts;
}

BundleInfo describeBundle(const TrainingJob& job, const TrainingData& d, const ModelSpec& spec,
                          const ClassificationMetrics& test, const TrainReport& report) {
  BundleInfo info;
  info.model_id = absl::StrCat(spec.architecture, "-", spec.uq_method, "-", job.input_set, "-w",
                               job.windows.window_samples, "-s", job.training.seed);
  info.spec = spec;
  info.class_names = d.dataset.class_names;
  info.input_channels = d.channels;
  info.sample_rate_hz = d.spec.rate_hz;
  info.windows = job.windows;
  info.normalizer = d.parts.normalizer;
  // The standstill rule travels with the model when the network reads its speed channels.
  const auto& speeds = d.spec.idle.speed_channels;
  if (std::all_of(speeds.begin(), speeds.end(), [&](const std::string& s) {
        return std::find(d.channels.begin(), d.channels.end(), s) != d.channels.end();
      })) {
    info.idle = d.spec.idle;
  }
  auto& p = info.provenance;
  p.created_by = job.created_by;
  p.created_utc = utcNow();
  p.dataset = job.data;
  p.input_set = job.input_set;
  p.split = job.split;
  p.split_classes = d.split_classes;
  p.train_windows = d.parts.train.count;
  p.validation_windows = d.parts.validation.count;
  p.test_windows = d.parts.test.count;
  p.training = job.training;
  if (!report.trainer.empty()) p.training.trainer = report.trainer;  // what "auto" chose
  p.best_epoch = report.best_epoch;
  p.temperature = report.temperature;
  p.train_seconds = report.seconds;
  p.train_windows_per_s = report.windows_per_second;
  p.test = TestScores::of(test);
  return info;
}

absl::StatusOr<WindowsSeen> windowsSeen(const TerrainClassifier& model, const WindowBatch& batch) {
  auto prediction = model.predict(batch);
  if (!prediction.ok()) return prediction.status();
  WindowsSeen seen;
  const auto& h = prediction->predictive_entropy;
  seen.entropy.assign(h.data(), h.data() + h.size());
  for (int i = 0; i < prediction->windows(); ++i)
    seen.predicted.push_back(prediction->predictedClass(i));
  return seen;
}

absl::StatusOr<NoveltyModel> fitNoveltySeen(const TerrainClassifier& model,
                                            const WindowBatch& train, const WindowBatch& validation,
                                            const WindowsSeen& seen_validation, int classes,
                                            double false_alarm) {
  auto train_features = model.features(train.data.data(), train.count);
  if (!train_features.ok()) return train_features.status();
  auto validation_features = model.features(validation.data.data(), validation.count);
  if (!validation_features.ok()) return validation_features.status();
  return NoveltyModel::fit(
      train, validation, seen_validation.entropy, classes, false_alarm, &*train_features,
      &*validation_features,
      seen_validation.predicted.empty() ? nullptr : &seen_validation.predicted);
}

absl::StatusOr<NoveltyModel> fitNovelty(const TerrainClassifier& model, const WindowBatch& train,
                                        const WindowBatch& validation, int classes,
                                        double false_alarm) {
  auto seen = windowsSeen(model, validation);
  if (!seen.ok()) return seen.status();
  return fitNoveltySeen(model, train, validation, *seen, classes, false_alarm);
}

TrainOptions retrainOptions(const TrainOptions& run, int best_epoch,
                            const std::vector<int>& member_best_epochs, int members) {
  TrainOptions o = run;
  o.schedule_epochs = std::max(run.schedule_epochs, run.epochs);
  o.member_epochs.clear();
  if (members > 1 && member_best_epochs.size() == static_cast<std::size_t>(members)) {
    o.member_epochs = member_best_epochs;
    o.epochs = *std::max_element(member_best_epochs.begin(), member_best_epochs.end());
  } else {
    o.epochs = std::max(1, best_epoch);
  }
  o.patience = o.epochs;
  o.keep_best_epoch = false;  // the run chose the epochs on its validation part
  o.fit_temperature = false;
  return o;
}

absl::StatusOr<RetrainedNetwork> retrainNetwork(const ModelSpec& spec, int channels, int window,
                                                int classes, const TrainOptions& options,
                                                const WindowBatch& train,
                                                const WindowBatch& calibration,
                                                const RunTemperature& run,
                                                const EpochCallback& on_epoch) {
  auto model = TerrainClassifier::create(spec, channels, window, classes, options.seed);
  if (!model.ok()) return model.status();
  auto report = model->train(train, calibration, options, on_epoch);
  if (!report.ok()) return report.status();
  if (calibration.count == 0 || !options.fit_temperature) {
    if (auto s = model->setTemperature(static_cast<float>(run.temperature)); !s.ok()) return s;
    report->temperature = run.temperature;
    report->temperature_at_lower_bound = run.at_lower_bound;
  }
  return RetrainedNetwork{std::move(*model), std::move(*report)};
}

namespace {

// What retrainOnValidation leaves for the novelty model and the provenance.
struct RunValidation {
  WindowsSeen seen;         // the run's view of the validation part
  TrainOptions retraining;  // what the final network trained with
};

// TrainingJob::retrain_on_validation: `model`, trained on d's training part with `report`,
// replaced by the same network trained again on training + validation (retrainOptions) with
// the run's temperature; returns the run's view of the validation part.
absl::StatusOr<RunValidation> retrainOnValidation(const TrainingJob& job, const TrainingData& d,
                                                  TerrainClassifier& model, TrainReport& report,
                                                  std::ostream& progress) {
  auto seen = windowsSeen(model, d.parts.validation);
  if (!seen.ok()) return seen.status();
  RunValidation run{std::move(*seen), {}};
  const TrainOptions options = retrainOptions(
      job.training, report.best_epoch, report.member_best_epochs, job.model.ensemble_members);
  const WindowBatch all = concatenate(d.parts.train, d.parts.validation);
  auto retrained = retrainNetwork(
      job.model, static_cast<int>(d.channels.size()), job.windows.window_samples,
      static_cast<int>(d.dataset.class_names.size()), options, all, WindowBatch{},
      {report.temperature, report.temperature_at_lower_bound}, epochPrinter(job, progress));
  if (!retrained.ok()) return retrained.status();
  TrainReport& again = retrained->report;
  again.validation_nll_before_temperature = report.validation_nll_before_temperature;
  again.validation_nll_after_temperature = report.validation_nll_after_temperature;
  again.member_best_epochs = report.member_best_epochs;
  again.best_epoch = report.best_epoch;
  progress << absl::StrFormat(
      "  retrained on training + validation (%d windows, %s) in %.1f s, with the run's "
      "temperature %.3f\n",
      all.count,
      options.member_epochs.empty()
          ? absl::StrCat(options.epochs, " epochs")
          : absl::StrCat(absl::StrJoin(options.member_epochs, "/"), " epochs per member"),
      again.seconds, report.temperature);
  model = std::move(retrained->model);
  report = std::move(retrained->report);
  run.retraining = options;
  return run;
}

}  // namespace

absl::StatusOr<TrainResult> trainBundle(const TrainingJob& job, std::ostream& progress) {
  auto loaded = loadTrainingData(job.data, job.root, job.input_set, nullptr, job.windows, job.split,
                                 std::nullopt);
  if (!loaded.ok()) return loaded.status();
  // A spec that cannot be built is the user's first mistake to hear about, before the split's.
  if (auto s = validateModelSpec(job.model, static_cast<int>(loaded->channels.size()),
                                 job.windows.window_samples,
                                 static_cast<int>(loaded->dataset.class_names.size()));
      !s.ok())
    return s;
  if (auto s = leaveOutUntrainedClasses(*loaded); !s.ok()) return s;
  return trainBundle(job, *loaded, progress);
}

absl::StatusOr<TrainResult> trainBundle(const TrainingJob& job, const TrainingData& d,
                                        std::ostream& progress) {
  const auto& classes = d.dataset.class_names;
  printParts(progress, d);
  auto model = TerrainClassifier::create(job.model, static_cast<int>(d.channels.size()),
                                         job.windows.window_samples,
                                         static_cast<int>(classes.size()), job.training.seed);
  if (!model.ok()) return model.status();
  auto report =
      model->train(d.parts.train, d.parts.validation, job.training, epochPrinter(job, progress));
  if (!report.ok()) return report.status();
  progress << absl::StrFormat(
      "  trained in %.1f s (%.0f windows/s); temperature %.3f (validation NLL %.4f -> %.4f)\n",
      report->seconds, report->windows_per_second, report->temperature,
      report->validation_nll_before_temperature, report->validation_nll_after_temperature);
  if (report->temperature_at_lower_bound) printTemperatureAtBound(progress);
  if (report->averaged_epochs > 0) {
    progress << absl::StrFormat(
        "  weights averaged over the last %d epochs: %s (the last member's best epoch: %d)\n",
        report->averaged_epochs,
        std::isnan(report->averaged_validation_loss)
            ? std::string("no validation part to judge them on")
            : absl::StrFormat("validation loss %.4f", report->averaged_validation_loss),
        report->best_epoch);
  }
  printOffsetSpread(progress, d.channels, report->augment_offset_spread,
                    job.training.member_offset_scales);
  std::optional<RunValidation> run;
  if (job.retrain_on_validation && d.parts.validation.count > 0) {
    auto r = retrainOnValidation(job, d, *model, *report, progress);
    if (!r.ok()) return r.status();
    run = std::move(*r);
  }
  auto prediction = model->predict(d.parts.test);
  if (!prediction.ok()) return prediction.status();
  TrainResult result;
  result.report = *report;
  result.class_names = classes;
  result.test = computeMetrics(*prediction, d.parts.test.labels, static_cast<int>(classes.size()));
  result.outcomes = windowOutcomes(*prediction, d.parts.test.labels);
  result.train_windows = static_cast<std::size_t>(d.parts.train.count);
  result.validation_windows = static_cast<std::size_t>(d.parts.validation.count);
  result.test_windows = static_cast<std::size_t>(d.parts.test.count);

  TrainingJob described = job;
  if (run) described.training = run->retraining;
  auto info = describeBundle(described, d, model->spec(), result.test, *report);
  if (run) {  // no window is held out from the retrained network
    info.provenance.train_windows = d.parts.train.count + d.parts.validation.count;
    info.provenance.validation_windows = 0;
    info.provenance.retrained_on_validation = true;
  }
  if (d.parts.validation.count > 0) {
    const int classes = static_cast<int>(d.dataset.class_names.size());
    auto novelty = run ? fitNoveltySeen(*model, d.parts.train, d.parts.validation, run->seen,
                                        classes, job.novelty_false_alarm)
                       : fitNovelty(*model, d.parts.train, d.parts.validation, classes,
                                    job.novelty_false_alarm);
    if (!novelty.ok()) return novelty.status();
    const int kept = novelty->density ? novelty->density->classesKept() : 0;
    const int features = novelty->feature_density ? novelty->feature_density->dims() : 0;
    const int patch = novelty->waveform ? novelty->waveform->patch() : 0;
    progress << absl::StrFormat(
        "  novelty: terrain density over %d classes, feature density over %d network features, "
        "waveforms over %d-sample patches and entropy; %g %% of validation flagged\n",
        kept, features, patch, 100.0 * novelty->false_alarm);
    info.novelty = std::move(*novelty);
  }
  ModelBundle bundle(std::move(info), std::move(*model));
  auto false_alarms = testFalseAlarms(bundle, *prediction, d.parts.test);
  if (!false_alarms.ok()) return false_alarms.status();
  result.known_flagged_share = *false_alarms;
  if (d.unseen_test.count > 0) {
    auto unseen = scoreLeftOut(bundle, d, *prediction);
    if (!unseen.ok()) return unseen.status();
    result.unseen = std::move(*unseen);
  }
  if (auto s = bundle.save(job.out_dir); !s.ok()) return s;
  return result;
}

}  // namespace regolith::classifier
