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

absl::StatusOr<FitResult> retrainAndSave(const FitJob& c, const classifier::TrainingData& l,
                                         const FinalParts& final_parts, const Candidate& chosen,
                                         bool chose_defaults, int study_runs) {
  classifier::TrainOptions final_training = classifier::retrainOptions(
      chosen.training, chosen.best_epoch, chosen.member_best_epochs, chosen.spec.ensemble_members);
  // Any calibration windows serve the temperature (and the novelty threshold) alone.
  const bool calibrates = final_parts.calibration.count > 0;
  final_training.fit_temperature = calibrates && chosen.training.fit_temperature;
  const int classes = static_cast<int>(l.dataset.class_names.size());
  auto retrained = classifier::retrainNetwork(
      chosen.spec, static_cast<int>(l.channels.size()), l.parts.train.window, classes,
      final_training, final_parts.train, final_parts.calibration,
      {chosen.temperature, chosen.temperature_at_lower_bound});
  if (!retrained.ok()) return retrained.status();
  classifier::TerrainClassifier& model = retrained->model;
  const classifier::TrainReport& report = retrained->report;

  auto prediction = model.predict(l.parts.test);
  if (!prediction.ok()) return prediction.status();
  FitResult result;
  result.chose_defaults = chose_defaults;
  result.class_names = l.dataset.class_names;
  result.test = classifier::computeMetrics(*prediction, l.parts.test.labels, classes);
  result.retrained = {
      final_parts.train.count,          final_parts.calibration.count,  final_training.epochs,
      final_training.member_epochs,     final_training.schedule_epochs, report.temperature,
      report.temperature_at_lower_bound};
  classifier::TrainingJob job = c.train;
  job.model = chosen.spec;
  job.training = final_training;
  auto info = classifier::describeBundle(job, l, model.spec(), result.test, report);
  info.provenance.train_windows = final_parts.train.count;
  info.provenance.validation_windows = final_parts.calibration.count;
  info.provenance.retrained_on_validation = true;
  auto novelty = calibrates
                     ? classifier::fitNovelty(model, final_parts.train, final_parts.calibration,
                                              classes, c.train.novelty_false_alarm)
                     : classifier::fitNoveltySeen(model, l.parts.train, l.parts.validation,
                                                  chosen.validation_seen, classes,
                                                  c.train.novelty_false_alarm);
  if (!novelty.ok()) return novelty.status();
  info.novelty = std::move(*novelty);
  info.provenance.fit = classifier::FitChoice{c.budget_s, chose_defaults, study_runs};
  classifier::ModelBundle bundle(std::move(info), std::move(model));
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
