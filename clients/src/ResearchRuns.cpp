// Running the research commands once parsed: resolve the flags, then the one that was given.
#include <algorithm>
#include <cmath>
#include <fstream>
#include <iostream>

#include "CliOutput.h"
#include "ClusterRuns.h"
#include "ResearchCommands.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/Version.h"
#include "regolith/classifier/Dataset.h"
#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/clients/Duration.h"
#include "regolith/clients/EvalReport.h"
#include "regolith/clients/Predictions.h"
#include "regolith/clients/ReportPage.h"
#include "regolith/clients/StudyReport.h"
#include "regolith/tuning/Hyperband.h"

namespace regolith::clients {
namespace {

// --window-s / --step-s: samples at the dataset's own clock, read from its spec.
absl::Status windowsInSeconds(const std::string& data, const std::string& root,
                              telemetry::WindowSpec& windows, const WindowSeconds& seconds) {
  if (data.empty() || (seconds.window() <= 0 && seconds.step() <= 0)) return absl::OkStatus();
  auto spec = classifier::resolveDatasetSpec(data, root);
  if (!spec.ok()) return spec.status();
  auto resolved =
      telemetry::windowsFromSeconds(windows, seconds.window(), seconds.step(), spec->rate_hz);
  if (!resolved.ok()) return resolved.status();
  windows = *resolved;
  return absl::OkStatus();
}

// --spectrogram-frame-s / --spectrogram-hop-s: the network's samples (rate / subsample). Only
// for a spectrogram front end, or (`for_search`) for a search that may choose one: there a
// frame that does not fit is no error, and the search leaves the spectrogram out.
absl::Status spectrogramInSeconds(classifier::TrainingJob& job, const SpectrogramSeconds& s,
                                  bool for_search = false) {
  if (job.data.empty() || (!classifier::readsSpectrogram(job.model) && !for_search))
    return absl::OkStatus();
  auto spec = classifier::resolveDatasetSpec(job.data, job.root);
  if (!spec.ok()) return spec.status();
  const double rate = spec->rate_hz / std::max(1, job.windows.stride);
  const double frame = std::round(s.frame_s * rate), hop = std::round(s.hop_s * rate);
  const bool fits = frame >= 4 && frame <= job.windows.window_samples;
  if (!fits && !for_search) {
    return absl::InvalidArgumentError(
        absl::StrCat("--spectrogram-frame-s ", s.frame_s, " at ", rate, " Hz is ", frame,
                     " samples; it needs 4 to the window's ", job.windows.window_samples));
  }
  job.model.spectrogram_frame = static_cast<int>(std::min(frame, 1e6));
  job.model.spectrogram_hop = static_cast<int>(std::clamp(hop, 1.0, 1e6));
  return absl::OkStatus();
}

// The novelty figures of a test part, printed and into its JSON: the false alarms on known
// terrain and, where the split left classes out, the unseen terrain.
void reportNovelty(const std::optional<double>& known_flagged_share,
                   const std::optional<classifier::UnseenTerrain>& unseen, nlohmann::json& j) {
  if (known_flagged_share) {
    classifier::printKnownFlagged(std::cout, *known_flagged_share);
    j["known_flagged_share"] = *known_flagged_share;
  }
  if (unseen) {
    classifier::printUnseen(std::cout, *unseen);
    j["unseen_terrain"] = classifier::unseenJson(*unseen);
  }
}

}  // namespace

int ResearchCommands::run() {
  const bool mine = *simulate_ || *train_ || *fit_ || *tune_ || *tune_report_ || *eval_ ||
                    *data_summary_ || *demo_;
  if (!mine) return -1;
  if (mpi_ != nullptr && mpi_->size() > 1 && !usesMpi()) {
    if (mpi_->rank() > 0) return 0;  // rank 0 says why, once
    return report(absl::FailedPreconditionError(
                      "only `tune` and `train --cross-validate` run over MPI; start this "
                      "command without mpirun"),
                  "mpirun");
  }
  if (const int rc = resolveFlags(); rc != 0) return rc;
  for (auto group : {&ResearchCommands::runData, &ResearchCommands::runStudies,
                     &ResearchCommands::runTraining}) {
    if (const int rc = (this->*group)(); rc >= 0) return rc;
  }
  return -1;
}

bool ResearchCommands::usesMpi() const {
  return (*tune_ && !print_schedule_) || (*train_ && cross_validate_);
}

int ResearchCommands::resolveFlags() {
  auto by = classifier::splitByFromName(split_by_);
  if (!by.ok()) return report(by.status(), "--split-by");
  for (auto* split :
       {&tc_.split, &eval_split_, &summary_split_, &fit_cmd_.train.split, &tune_cmd_.train.split}) {
    split->by = *by;
  }
  struct Resolve {
    const char* command;
    classifier::TrainingJob* job;
    const WindowSeconds* seconds;
  };
  for (const auto& [command, job, seconds] :
       {Resolve{"train", &tc_, &train_seconds_}, Resolve{"tune", &tune_cmd_.train, &tune_seconds_},
        Resolve{"fit", &fit_cmd_.train, &fit_seconds_}}) {
    if (auto s = windowsInSeconds(job->data, job->root, job->windows, *seconds); !s.ok())
      return report(s, command);
    job->created_by = absl::StrCat("regolith ", REGOLITH_VERSION, " ", command);
  }
  if (!tc_.model.member_front_ends.empty() && tc_.model.uq_method != "ensemble") {
    return report(absl::InvalidArgumentError(absl::StrCat(
                      "--member-front-ends: only an ensemble's members have front ends of "
                      "their own; --uq is ",
                      tc_.model.uq_method)),
                  "train");
  }
  if (auto s = spectrogramInSeconds(tc_, train_spectrogram_); !s.ok()) return report(s, "train");
  if (auto s = spectrogramInSeconds(fit_cmd_.train, SpectrogramSeconds{}, true); !s.ok())
    return report(s, "fit");
  if (auto s = windowsInSeconds(data_path_, data_root_, summary_windows_, summary_seconds_);
      !s.ok())
    return report(s, "data summary");
  tc_.training.fit_temperature = !no_temperature_;
  tc_.training.keep_best_epoch = !last_epoch_;
  tc_.training.class_weighting = !no_class_weights_;
  return 0;
}

int ResearchCommands::runData() {
  if (*simulate_) {
    auto r = simulate(sim_, std::cout);
    if (!r.ok()) return report(r.status(), "simulate");
    std::cout << absl::StrFormat("wrote %d logs (%d samples) and %s\n", r->logs.size(), r->samples,
                                 r->ground_truth);
    return 0;
  }
  if (*demo_) {
    if (demo_view_) {
      blockStopSignals();  // before the demo's threads start: Ctrl-C ends the view, then the demo
      demo_options_.view = [this](const std::string& address) {
        return serveGroundStation(address, ConnectionOptions{}, view_flags_);
      };
    }
    return runDemo(demo_options_);
  }
  if (*data_summary_) {
    auto j = summariseDataset(data_path_, data_root_, summary_windows_, summary_split_, std::cout);
    if (!j.ok()) return report(j.status(), "data summary");
    writeJson(json_path_, *j);
    return 0;
  }

  return -1;
}

int ResearchCommands::runStudies() {
  if (*tune_) {
    auto method = regolith::tuning::methodFromName(tune_method_);
    if (!method.ok()) return report(method.status(), "--method");
    tune_cmd_.study.method = *method;
    if (print_schedule_) {
      auto text = tuning::describeSchedule(tune_cmd_.study.min_budget, tune_cmd_.study.max_budget,
                                           tune_cmd_.study.eta, tune_cmd_.study.iterations);
      if (!text.ok()) return report(text.status(), "tune");
      std::cout << *text;
      return 0;
    }
    if (tune_cmd_.train.data.empty() || tune_cmd_.study.out_dir.empty()) {
      return report(
          absl::InvalidArgumentError("--data and --out are required (or --print-schedule)"),
          "tune");
    }
    const bool on_cluster = mpi_ != nullptr && mpi_->size() > 1;
    std::vector<tuning::TrainingStudyJob> studies = {tune_cmd_};
    if (!grid_yaml_.empty()) {
      auto grid = tuning::gridStudies(tune_cmd_, grid_yaml_);
      if (!grid.ok()) return report(grid.status(), "tune");
      studies = std::move(*grid);
    }
    nlohmann::json result;
    if (on_cluster) {
      const int rc =
          runStudiesOnCluster(*mpi_, cluster_flags_, studies, !grid_yaml_.empty(), result);
      if (rc != 0 || mpi_->rank() > 0) return rc;
    } else if (grid_yaml_.empty()) {
      auto summary = tuning::runTrainingStudy(tune_cmd_, std::cout);
      if (!summary.ok()) return report(summary.status(), "tune");
      result = *summary;
    } else {
      auto finished = tuning::runStudyGrid(studies, std::cout);
      if (!finished.ok()) return report(finished.status(), "tune");
      result = *finished;
    }
    if (grid_yaml_.empty()) {
      writeJson(json_path_, result);
      return 0;
    }
    auto summary = writeStudyReport(tune_cmd_.study.out_dir);
    if (!summary.ok()) return report(summary.status(), "tune");
    std::cout << absl::StrFormat("report: %s/report.html (%d candidates, %d selected)\n",
                                 tune_cmd_.study.out_dir, (*summary)["candidates"].get<int>(),
                                 (*summary)["selected"].get<int>());
    (*summary)["studies"] = result;
    writeJson(json_path_, *summary);
    return 0;
  }
  if (*fit_) {
    auto budget = parseDuration(fit_budget_);
    if (!budget.ok()) return report(budget.status(), "fit");
    fit_cmd_.budget_s = *budget;
    auto r = tuning::fitBundle(fit_cmd_, std::cout);
    if (!r.ok()) return report(r.status(), "fit");
    const auto report_path = fit_cmd_.train.out_dir + "/report.html";
    auto html = evalReportHtml(
        {absl::StrCat("regolith fit: ", r->chose_defaults ? "defaults" : "BOHB incumbent"),
         fit_cmd_.train.out_dir, fit_cmd_.train.data, ""},
        r->test, r->class_names, r->test_windows);
    if (!html.ok()) return report(html.status(), "fit");
    if (auto s = writeText(report_path, *html); !s.ok()) return report(s, "fit");
    std::cout << "report written to " << report_path << "\n";
    writeJson(json_path_, r->summary);
    return 0;
  }
  if (*tune_report_) {
    auto r = writeStudyReport(studies_dir_);
    if (!r.ok()) return report(r.status(), "tune-report");
    std::cout << "report: " << studies_dir_ << "/report.html (" << (*r)["candidates"]
              << " candidates, " << (*r)["selected"] << " selected)\n";
    writeJson(json_path_, *r);
    return 0;
  }
  return -1;
}

absl::StatusOr<classifier::SplitOptions> ResearchCommands::evalSplit(
    const std::string& model_dir) const {
  auto info = classifier::ModelBundle::readInfo(model_dir);
  if (!info.ok()) return info.status();
  classifier::SplitOptions split = info->provenance.split;
  const auto given = [&](const char* flag) { return eval_->count(flag) > 0; };
  if (given("--split-by")) split.by = eval_split_.by;
  if (given("--block-seconds")) split.block_seconds = eval_split_.block_seconds;
  if (given("--folds")) split.folds = eval_split_.folds;
  if (given("--fold")) split.fold = eval_split_.fold;
  if (given("--split-seed")) split.seed = eval_split_.seed;
  return split;
}

int ResearchCommands::runTraining() {
  if (*train_ && cross_validate_ && mpi_ != nullptr && mpi_->size() > 1) {
    nlohmann::json summary;
    const int rc = crossValidateOnCluster(*mpi_, cluster_flags_, tc_, summary);
    if (rc == 0 && mpi_->rank() == 0) writeJson(json_path_, summary);
    return rc;
  }
  if (*train_ && cross_validate_) {
    auto cv = classifier::crossValidate(tc_, std::cout);
    if (!cv.ok()) return report(cv.status(), "train");
    writeJson(json_path_, classifier::crossValidationJson(*cv));
    return 0;
  }
  if (*train_) {
    auto r = classifier::trainBundle(tc_, std::cout);
    if (!r.ok()) return report(r.status(), "train");
    std::cout << "test part (" << classifier::splitByName(tc_.split.by) << " split"
              << (tc_.split.folds > 1 ? ", fold " + std::to_string(tc_.split.fold) + " of " +
                                            std::to_string(tc_.split.folds)
                                      : "")
              << ", seed " << tc_.split.seed << "):\n";
    classifier::printMetrics(std::cout, r->test, r->class_names);
    auto j = classifier::metricsJson(r->test, r->class_names);
    reportNovelty(r->known_flagged_share, r->unseen, j);
    std::cout << "bundle written to " << tc_.out_dir << "\n";
    writeJson(json_path_, j);
    return 0;
  }
  if (*eval_) return runEval();
  return -1;
}

// `regolith eval` on one bundle, or on a cross-validation's folder (runFoldsEval).
int ResearchCommands::runEval() {
  auto part = classifier::splitPartFromName(eval_part_);
  if (!part.ok()) return report(part.status(), "eval");
  if (prediction_vectors_ && predictions_path_.empty()) {
    return report(absl::InvalidArgumentError("--prediction-vectors needs --predictions FILE"),
                  "eval");
  }
  if (isCrossValidationFolder(model_dir_))
    return runFoldsEval({*part, eval_precision_, prediction_vectors_, unseen_from_untrained_logs_,
                         eval_false_alarm_});
  auto split = evalSplit(model_dir_);
  if (!split.ok()) return report(split.status(), "eval");
  auto m = classifier::evaluateBundle(model_dir_, data_path_, data_root_, *split,
                                      {*part, eval_precision_, prediction_vectors_,
                                       unseen_from_untrained_logs_, eval_false_alarm_});
  if (!m.ok()) return report(m.status(), "eval");
  std::cout << classifier::splitPartName(m->part) << " part: " << classifier::splitByName(split->by)
            << " split"
            << (split->by == classifier::SplitBy::kBlocks
                    ? absl::StrFormat(" (%g-s blocks)", split->block_seconds)
                    : "")
            << (split->folds > 1 ? absl::StrFormat(", fold %d of %d", split->fold, split->folds)
                                 : "")
            << ", seed " << split->seed << "\n";
  if (m->part_trained_on) classifier::printPartTrainedOn(std::cout, m->part);
  std::cout << "inference: " << m->inference_precision << "\n";
  if (!predictions_path_.empty()) {
    if (auto s = writePredictions(predictions_path_, *m); !s.ok()) return report(s, "eval");
  }
  classifier::printMetrics(std::cout, m->metrics, m->class_names);
  auto j = classifier::metricsJson(m->metrics, m->class_names);
  j["inference_precision"] = m->inference_precision;
  j["part"] = classifier::splitPartName(m->part);
  j["part_trained_on"] = m->part_trained_on;
  if (m->novelty_false_alarm) {
    std::cout << absl::StrFormat("  novelty threshold: flags %g %% of validation windows%s\n",
                                 100.0 * *m->novelty_false_alarm,
                                 eval_false_alarm_ > 0 ? " (--novelty-false-alarm)" : "");
    j["novelty_false_alarm"] = *m->novelty_false_alarm;
  }
  if (m->novelty_quantiles_recomputed_from > 0) {
    classifier::printNoveltyQuantilesRecomputed(std::cout, m->novelty_quantiles_recomputed_from);
    j["novelty_quantiles_recomputed_from"] = m->novelty_quantiles_recomputed_from;
  }
  reportNovelty(m->known_flagged_share, m->unseen, j);
  writeJson(json_path_, j);
  if (!report_path_.empty()) {
    auto html = evalReportHtml({"Regolith evaluation", model_dir_, data_path_, ""}, m->metrics,
                               m->class_names, m->windows);
    if (!html.ok()) return report(html.status(), "eval");
    if (auto s = writeText(report_path_, *html); !s.ok()) return report(s, "eval");
    std::cout << "report written to " << report_path_ << "\n";
  }
  return 0;
}

}  // namespace regolith::clients
