#include "FinalFit.h"

#include <algorithm>
#include <map>

#include "regolith/classifier/ModelBundle.h"

namespace regolith::tuning {

FinalFitRows finalFitRows(const classifier::WindowBatch& v) {
  const auto known = [&](const std::vector<std::int32_t>& ids) {
    return ids.size() == v.labels.size() && std::find(ids.begin(), ids.end(), -1) == ids.end();
  };
  const std::vector<std::int32_t>* ids = known(v.units)        ? &v.units
                                         : known(v.recordings) ? &v.recordings
                                                               : nullptr;
  // Each unit's side, decided when its class first reaches it.
  std::map<std::int32_t, bool> calibrates;  // unit -> side
  std::map<std::int32_t, int> dealt;        // class -> units dealt so far
  FinalFitRows rows;
  for (int i = 0; i < v.count; ++i) {
    const auto unit = ids ? (*ids)[static_cast<std::size_t>(i)] : i;
    auto side = calibrates.find(unit);
    if (side == calibrates.end()) {
      const int order = dealt[v.labels[static_cast<std::size_t>(i)]]++;
      side = calibrates.emplace(unit, order % 2 == 0).first;
    }
    (side->second ? rows.calibration : rows.training).push_back(i);
  }
  return rows;
}

FinalParts finalParts(const classifier::PreparedData& parts, bool hold_out_calibration) {
  if (!hold_out_calibration) return {classifier::concatenate(parts.train, parts.validation), {}};
  const FinalFitRows rows = finalFitRows(parts.validation);
  return {
      classifier::concatenate(parts.train, classifier::selectRows(parts.validation, rows.training)),
      classifier::selectRows(parts.validation, rows.calibration)};
}

namespace {

// The novelty model of a network retrained on training + validation, scored against the
// validation part as its run saw it: the run's predictive entropies and predicted classes (kept
// by the study), so the entropy's quantiles come from windows the scoring network never trained
// on. The densities are fitted on the training part alone; the feature density reads the
// retrained network's features, whose validation quantiles come from windows it trained on
// (no held-out window is left), which makes them tighter than on new ground.
absl::StatusOr<classifier::NoveltyModel> runsNovelty(const classifier::TerrainClassifier& model,
                                                     const classifier::TrainingData& l,
                                                     const Candidate& run, int classes,
                                                     double false_alarm) {
  auto train_features = model.features(l.parts.train.data.data(), l.parts.train.count);
  if (!train_features.ok()) return train_features.status();
  auto validation_features =
      model.features(l.parts.validation.data.data(), l.parts.validation.count);
  if (!validation_features.ok()) return validation_features.status();
  return classifier::NoveltyModel::fit(
      l.parts.train, l.parts.validation, run.validation_entropy, classes, false_alarm,
      &*train_features, &*validation_features,
      run.validation_predicted.empty() ? nullptr : &run.validation_predicted);
}

}  // namespace

absl::StatusOr<FitResult> retrainAndSave(const FitJob& c, const classifier::TrainingData& l,
                                         const FinalParts& final_parts, const Candidate& chosen,
                                         bool chose_defaults, int study_runs) {
  classifier::TrainOptions final_training = chosen.training;
  final_training.schedule_epochs =
      std::max(chosen.training.schedule_epochs, chosen.training.epochs);
  // Each member its own best epoch, when the run says which.
  const auto& members = chosen.member_best_epochs;
  if (members.size() > 1 &&
      members.size() == static_cast<std::size_t>(chosen.spec.ensemble_members)) {
    final_training.member_epochs = members;
    final_training.epochs = *std::max_element(members.begin(), members.end());
  } else {
    final_training.epochs = chosen.best_epoch;
  }
  final_training.patience = final_training.epochs;
  // The run chose the epoch count on its validation part; any calibration windows serve the
  // temperature (and the novelty threshold) alone.
  final_training.keep_best_epoch = false;
  const bool calibrates = final_parts.calibration.count > 0;
  final_training.fit_temperature = calibrates && chosen.training.fit_temperature;
  const int classes = static_cast<int>(l.dataset.class_names.size());
  auto model =
      classifier::TerrainClassifier::create(chosen.spec, static_cast<int>(l.channels.size()),
                                            l.parts.train.window, classes, final_training.seed);
  if (!model.ok()) return model.status();
  auto report = model->train(final_parts.train, final_parts.calibration, final_training);
  if (!report.ok()) return report.status();
  if (!calibrates) {
    if (auto s = model->setTemperature(static_cast<float>(chosen.temperature)); !s.ok()) return s;
    report->temperature = chosen.temperature;
    report->temperature_at_lower_bound = chosen.temperature_at_lower_bound;
  }

  auto prediction = model->predict(l.parts.test);
  if (!prediction.ok()) return prediction.status();
  FitResult result;
  result.chose_defaults = chose_defaults;
  result.class_names = l.dataset.class_names;
  result.test = classifier::computeMetrics(*prediction, l.parts.test.labels, classes);
  result.retrained = {
      final_parts.train.count,           final_parts.calibration.count,  final_training.epochs,
      final_training.member_epochs,      final_training.schedule_epochs, report->temperature,
      report->temperature_at_lower_bound};
  classifier::TrainingJob job = c.train;
  job.model = chosen.spec;
  job.training = final_training;
  auto info = classifier::describeBundle(job, l, model->spec(), result.test, *report);
  info.provenance.train_windows = final_parts.train.count;
  info.provenance.validation_windows = final_parts.calibration.count;
  auto novelty = calibrates
                     ? classifier::fitNovelty(*model, final_parts.train, final_parts.calibration,
                                              classes, c.train.novelty_false_alarm)
                     : runsNovelty(*model, l, chosen, classes, c.train.novelty_false_alarm);
  if (!novelty.ok()) return novelty.status();
  info.novelty = std::move(*novelty);
  info.provenance.fit = classifier::FitChoice{c.budget_s, chose_defaults, study_runs};
  classifier::ModelBundle bundle(std::move(info), std::move(*model));
  auto false_alarms = classifier::testFalseAlarms(bundle, *prediction, l.parts.test);
  if (!false_alarms.ok()) return false_alarms.status();
  result.known_flagged_share = *false_alarms;
  if (l.unseen_test.count > 0) {
    auto unseen = classifier::scoreLeftOut(bundle, l, *prediction);
    if (!unseen.ok()) return unseen.status();
    result.unseen = std::move(*unseen);
  }
  if (auto s = bundle.save(c.train.out_dir); !s.ok()) return s;
  result.test_windows = {std::move(*prediction), l.parts.test.labels};
  return result;
}

}  // namespace regolith::tuning
