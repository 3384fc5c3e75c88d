// The research commands: simulate, train, fit, tune, tune-report, eval, data summary, demo.
#include "ResearchCommands.h"

#include <fstream>
#include <iostream>

#include "CliOutput.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "regolith/Version.h"
#include "regolith/classifier/Dataset.h"
#include "regolith/classifier/Evaluation.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/clients/Duration.h"
#include "regolith/clients/EvalReport.h"
#include "regolith/clients/Predictions.h"
#include "regolith/clients/StudyReport.h"
#include "regolith/tuning/Hyperband.h"

namespace regolith::clients {
namespace {

void addWindowFlags(CLI::App* app, telemetry::WindowSpec& w, WindowSeconds& seconds) {
  auto* window = app->add_option("--window", w.window_samples,
                                 "network inputs per window [samples] (instead of --window-s)");
  auto* step = app->add_option("--step", w.step_samples,
                               "window start every N samples (instead of --step-s)");
  seconds.window_samples = window;
  seconds.step_samples = step;
  app->add_option("--window-s", seconds.window_s, "window length [s] at the dataset's rate")
      ->excludes(window)
      ->capture_default_str();
  app->add_option("--step-s", seconds.step_s, "window step [s] at the dataset's rate")
      ->excludes(step)
      ->capture_default_str();
  app->add_option("--subsample", w.stride, "take every F-th sample (window spans (window-1)*F+1)")
      ->capture_default_str();
}

void addSplitFlags(CLI::App* app, classifier::SplitOptions& o, std::string& split_by) {
  app->add_option("--split-by", split_by, "blocks or recording (hold out whole logs)")
      ->capture_default_str();
  app->add_option("--block-seconds", o.block_seconds, "split block length [s]")
      ->capture_default_str();
  app->add_option("--folds", o.folds, "K-fold cross-validation over units (0: one 70/30 split)")
      ->capture_default_str();
  app->add_option("--fold", o.fold, "the test fold, in [0, folds)")->capture_default_str();
  app->add_option("--split-seed", o.seed)->capture_default_str();
}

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

}  // namespace

ResearchCommands::ResearchCommands(CLI::App& app, std::string& json_path) : json_path_(json_path) {
  addSimulate(app);
  addTrain(app);
  addFit(app);
  addTune(app);
  addEval(app);
  addData(app);
}

void ResearchCommands::addSimulate(CLI::App& app) {
  sim_.out_dir = "sim-out";
  simulate_ = app.add_subcommand(
      "simulate", "write a simulated site (site.tif) and labelled logs (logs/*.csv)");
  simulate_->add_option("--out", sim_.out_dir, "output folder")->capture_default_str();
  simulate_
      ->add_option("--gravel", sim_.site.gravel_fraction,
                   "share of the rock area that is gravel (a third class; leave it out of the "
                   "spec's classes to keep it as unseen terrain)")
      ->capture_default_str();
  simulate_->add_option("--rate-hz", sim_.rover.rate_hz, "log rate of every channel [Hz]")
      ->check(CLI::Range(5.0, 2000.0))
      ->capture_default_str();
  simulate_->add_option("--speed", sim_.rover.cruise_speed_m_s, "cruise speed [m/s]")
      ->check(CLI::Range(0.05, 5.0))
      ->capture_default_str();
  simulate_->add_option("--noise", sim_.rover.noise_scale, "sensor noise scale")
      ->capture_default_str();
  simulate_
      ->add_option("--stops-per-min", sim_.rover.random_stops_per_min, "random stops while driving")
      ->capture_default_str();
  simulate_->add_option("--traverses", sim_.traverses, "number of logs")->capture_default_str();
  simulate_->add_option("--waypoints", sim_.waypoints_per_traverse, "waypoints per traverse")
      ->capture_default_str();
  simulate_->add_option("--site-seed", sim_.site.seed, "site layout seed")->capture_default_str();
  simulate_->add_option("--seed", sim_.rover.seed, "rover and noise seed")->capture_default_str();
  simulate_->add_option("--width", sim_.site.width_m, "site width [m]")->capture_default_str();
  simulate_->add_option("--height", sim_.site.height_m, "site height [m]")->capture_default_str();
}

void ResearchCommands::addTrain(CLI::App& app) {
  train_ = app.add_subcommand("train", "train a model bundle on labelled-csv logs");
  train_->add_option("--data", tc_.data, "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  train_->add_option("--root", tc_.root, "dataset root, overriding the spec's");
  train_->add_option("--out", tc_.out_dir, "bundle folder to write")->required();
  train_
      ->add_option("--inputs", tc_.input_set, "input streams, e.g. imu or imu,joints; fused = all")
      ->capture_default_str();
  train_->add_option("--epochs", tc_.training.epochs)->capture_default_str();
  train_->add_option("--batch-size", tc_.training.batch_size)->capture_default_str();
  train_->add_option("--lr", tc_.training.learning_rate, "Adam learning rate")
      ->capture_default_str();
  train_->add_option("--patience", tc_.training.patience, "early-stopping patience [epochs]")
      ->capture_default_str();
  train_->add_flag("--cosine-lr,!--constant-lr", tc_.training.cosine_schedule,
                   "anneal the learning rate to 1/100 of --lr over --epochs (cosine; the "
                   "default), or keep it constant");
  train_->add_option("--seed", tc_.training.seed)->capture_default_str();
  train_->add_option("--threads", tc_.training.threads, "LibTorch threads (0: default)")
      ->capture_default_str();
  train_->add_option("--filters", tc_.model.filters, "conv filters per block")
      ->delimiter(',')
      ->capture_default_str();
  train_->add_option("--kernels", tc_.model.kernels, "conv kernel per block")
      ->delimiter(',')
      ->capture_default_str();
  train_->add_option("--pool", tc_.model.pool, "max-pool size")->capture_default_str();
  train_->add_option("--head", tc_.model.head, "cnn classifier input: gap or flatten")
      ->capture_default_str();
  train_
      ->add_option("--dropout-at", tc_.model.dropout_at,
                   "conv-block dropout: block (after each pool) or conv (the paper's)")
      ->capture_default_str();
  train_->add_option("--dropout", tc_.model.dropout)->capture_default_str();
  train_->add_option("--arch", tc_.model.architecture, "cnn, lstm, cnn-lstm, fcn, resnet, encoder")
      ->capture_default_str();
  train_
      ->add_option("--uq", tc_.model.uq_method, "none, mc-dropout, dropconnect, flipout, ensemble")
      ->capture_default_str();
  train_->add_option("--lstm-units", tc_.model.lstm_units, "LSTM units per layer (lstm, cnn-lstm)")
      ->delimiter(',')
      ->capture_default_str();
  train_->add_option("--members", tc_.model.ensemble_members, "ensemble members")
      ->capture_default_str();
  train_
      ->add_option("--member-uq", tc_.model.member_uq,
                   "ensemble members' own method: none or mc-dropout (E x M passes)")
      ->capture_default_str();
  train_->add_option("--prior-sigma", tc_.model.prior_sigma, "Flipout weight prior N(0, sigma^2)")
      ->capture_default_str();
  train_->add_option("--gradient-clip", tc_.training.gradient_clip, "max gradient norm (0: off)")
      ->capture_default_str();
  train_->add_flag("--no-temperature", no_temperature_, "skip temperature scaling on validation");
  train_->add_flag("--no-class-weights", no_class_weights_, "unweighted loss");
  train_->add_option("--mc-samples", tc_.model.mc_samples, "stochastic passes at inference")
      ->capture_default_str();
  addWindowFlags(train_, tc_.windows, train_seconds_);
  addSplitFlags(train_, tc_.split, split_by_);
  train_->add_flag("--cross-validate", cross_validate_,
                   "train every fold of --folds and report mean ± std");
  train_->add_option("--json", json_path_, "write the test metrics as JSON ('-' for stdout)");
}

void ResearchCommands::addFit(CLI::App& app) {
  fit_ = app.add_subcommand(
      "fit",
      "the paper's method in one command: BOHB within a budget, never worse than the defaults");
  fit_->add_option("--data", fit_cmd_.train.data,
                   "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  fit_->add_option("--root", fit_cmd_.train.root, "dataset root, overriding the spec's");
  fit_->add_option("--out", fit_cmd_.train.out_dir, "bundle folder to write (report, study inside)")
      ->required();
  fit_->add_option("--budget", fit_budget_, "wall-clock budget, e.g. 20m, 90s, 1h30m")
      ->capture_default_str();
  fit_->add_option("--workers", fit_cmd_.workers, "parallel study runs")->capture_default_str();
  fit_->add_option("--inputs", fit_cmd_.train.input_set, "input streams; fused = all")
      ->capture_default_str();
  fit_->add_option("--seed", fit_cmd_.train.training.seed)->capture_default_str();
  fit_->add_option("--epochs", fit_cmd_.train.training.epochs,
                   "the defaults' epochs and the study's largest budget")
      ->capture_default_str();
  addWindowFlags(fit_, fit_cmd_.train.windows, fit_seconds_);
  addSplitFlags(fit_, fit_cmd_.train.split, split_by_);
  fit_->add_option("--json", json_path_, "write fit.json here too ('-' for stdout)");
}

void ResearchCommands::addTune(CLI::App& app) {
  tune_ = app.add_subcommand("tune", "BOHB / Hyperband / random search over the paper's space");
  tune_->add_flag("--print-schedule", print_schedule_,
                  "print the brackets and total epochs, train nothing");
  tune_->add_option("--data", tune_cmd_.train.data,
                    "dataset spec (YAML), or a folder with dataset.yaml");
  tune_->add_option("--root", tune_cmd_.train.root, "dataset root, overriding the spec's");
  tune_->add_option("--out", tune_cmd_.study.out_dir,
                    "study folder (runs.jsonl, bundles/, incumbent/)");
  tune_->add_option("--inputs", tune_cmd_.train.input_set)->capture_default_str();
  tune_->add_option("--arch", tune_cmd_.train.model.architecture)->capture_default_str();
  tune_->add_option("--uq", tune_cmd_.train.model.uq_method)->capture_default_str();
  tune_->add_option("--mc-samples", tune_cmd_.train.model.mc_samples)->capture_default_str();
  tune_->add_option("--members", tune_cmd_.train.model.ensemble_members)->capture_default_str();
  tune_->add_option("--method", tune_method_, "bohb, hyperband or random")->capture_default_str();
  tune_->add_option("--min-budget", tune_cmd_.study.min_budget, "epochs")->capture_default_str();
  tune_->add_option("--max-budget", tune_cmd_.study.max_budget, "epochs")->capture_default_str();
  tune_->add_option("--eta", tune_cmd_.study.eta)->capture_default_str();
  tune_
      ->add_option("--iterations", tune_cmd_.study.iterations,
                   "Hyperband iterations (brackets run)")
      ->capture_default_str();
  tune_->add_option("--workers", tune_cmd_.study.workers, "parallel evaluations (threads)")
      ->capture_default_str();
  tune_->add_option("--seed", tune_cmd_.study.seed)->capture_default_str();
  tune_
      ->add_option("--lr", tune_cmd_.train.training.learning_rate,
                   "Adam learning rate unless tuned")
      ->capture_default_str();
  tune_->add_option("--space", tune_cmd_.space_yaml, "YAML overriding the search space");
  tune_->add_option("--json", json_path_, "write the study summary as JSON ('-' for stdout)");
  addWindowFlags(tune_, tune_cmd_.train.windows, tune_seconds_);
  addSplitFlags(tune_, tune_cmd_.train.split, split_by_);

  tune_->add_option(
      "--grid", grid_yaml_,
      "study grid YAML (inputs x uq x architectures x sequences): one study each, then a report");
  tune_report_ =
      app.add_subcommand("tune-report", "candidate table and figures over finished studies");
  tune_report_->add_option("--studies", studies_dir_, "a study folder or a folder of studies")
      ->required();
  tune_report_->add_option("--json", json_path_, "write the report as JSON ('-' for stdout)");
}

void ResearchCommands::addEval(CLI::App& app) {
  eval_ = app.add_subcommand("eval", "evaluate a bundle on the test part of labelled-csv logs");
  eval_->add_option("--model", model_dir_)->required();
  eval_->add_option("--data", data_path_, "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  eval_->add_option("--root", data_root_, "dataset root, overriding the spec's");
  addSplitFlags(eval_, eval_split_, split_by_);
  eval_->add_option("--json", json_path_, "write metrics as JSON ('-' for stdout)");
  eval_->add_option("--predictions", predictions_path_,
                    "write one row per test window (recording, span, label, probabilities, "
                    "entropy, MI): CSV for *.csv, JSON Lines otherwise");
  eval_->add_option("--report", report_path_,
                    "write an HTML report (confusion matrix, reliability diagram, entropy plots)");
}

void ResearchCommands::addData(CLI::App& app) {
  data_cmd_ = app.add_subcommand("data", "inspect datasets");
  data_cmd_->require_subcommand(1);
  data_summary_ = data_cmd_->add_subcommand("summary", "what a dataset spec yields");
  data_summary_
      ->add_option("--data", data_path_, "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  data_summary_->add_option("--root", data_root_, "dataset root, overriding the spec's");
  addWindowFlags(data_summary_, summary_windows_, summary_seconds_);
  addSplitFlags(data_summary_, summary_split_, split_by_);
  data_summary_->add_option("--json", json_path_, "write the summary as JSON ('-' for stdout)");

  demo_ = app.add_subcommand("demo", "run the whole mission path locally and summarise it");
  demo_->add_option("--out", demo_options_.out_dir, "output folder")->capture_default_str();
  demo_->add_option("--model", demo_options_.model_dir, "use this bundle instead of training one");
  demo_->add_option("--seed", demo_options_.seed)->capture_default_str();
  demo_->add_option("--epochs", demo_options_.epochs)->capture_default_str();
}

int ResearchCommands::run() {
  const bool mine = *simulate_ || *train_ || *fit_ || *tune_ || *tune_report_ || *eval_ ||
                    *data_summary_ || *demo_;
  if (!mine) return -1;
  if (const int rc = resolveFlags(); rc != 0) return rc;
  for (auto group : {&ResearchCommands::runData, &ResearchCommands::runStudies,
                     &ResearchCommands::runTraining}) {
    if (const int rc = (this->*group)(); rc >= 0) return rc;
  }
  return -1;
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
  if (auto s = windowsInSeconds(data_path_, data_root_, summary_windows_, summary_seconds_);
      !s.ok())
    return report(s, "data summary");
  tc_.training.fit_temperature = !no_temperature_;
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
  if (*demo_) return runDemo(demo_options_);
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
    if (grid_yaml_.empty()) {
      auto summary = tuning::runTrainingStudy(tune_cmd_, std::cout);
      if (!summary.ok()) return report(summary.status(), "tune");
      writeJson(json_path_, *summary);
      return 0;
    }
    auto studies = tuning::gridStudies(tune_cmd_, grid_yaml_);
    if (!studies.ok()) return report(studies.status(), "tune");
    auto finished = tuning::runStudyGrid(*studies, std::cout);
    if (!finished.ok()) return report(finished.status(), "tune");
    auto summary = writeStudyReport(tune_cmd_.study.out_dir);
    if (!summary.ok()) return report(summary.status(), "tune");
    std::cout << absl::StrFormat("report: %s/report.html (%d candidates, %d selected)\n",
                                 tune_cmd_.study.out_dir, (*summary)["candidates"].get<int>(),
                                 (*summary)["selected"].get<int>());
    (*summary)["studies"] = *finished;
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
    std::ofstream(report_path) << evalReportHtml(
        absl::StrCat("regolith fit: ", r->chose_defaults ? "defaults" : "BOHB incumbent", " on ",
                     fit_cmd_.train.data),
        r->test, r->class_names, r->test_windows);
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

int ResearchCommands::runTraining() {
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
    std::cout << "bundle written to " << tc_.out_dir << "\n";
    writeJson(json_path_, classifier::metricsJson(r->test, r->class_names));
    return 0;
  }
  if (*eval_) {
    auto m = classifier::evaluateBundle(model_dir_, data_path_, data_root_, eval_split_);
    if (!m.ok()) return report(m.status(), "eval");
    if (!predictions_path_.empty()) {
      if (auto s = writePredictions(predictions_path_, *m); !s.ok()) return report(s, "eval");
    }
    classifier::printMetrics(std::cout, m->metrics, m->class_names);
    auto j = classifier::metricsJson(m->metrics, m->class_names);
    if (m->unseen) {
      const auto& u = *m->unseen;
      std::cout << absl::StrFormat(
          "  unseen terrain (%s): %d windows, AUROC(entropy -> unseen) %.3f, AUROC(MI -> "
          "unseen) %.3f\n",
          absl::StrJoin(u.classes, ", "), u.windows, u.auroc_entropy, u.auroc_mutual_information);
      if (u.auroc_novelty) {
        std::cout << absl::StrFormat(
            "  novelty score: AUROC(novelty -> unseen) %.3f, %.1f %% of unseen windows flagged\n",
            *u.auroc_novelty, 100.0 * u.flagged_share.value_or(0));
      }
      j["unseen_terrain"] = classifier::unseenJson(u);
    }
    writeJson(json_path_, j);
    if (!report_path_.empty()) {
      std::ofstream html(report_path_);
      html << evalReportHtml("Regolith evaluation: " + model_dir_, m->metrics, m->class_names,
                             m->windows);
      if (!html)
        return report(absl::PermissionDeniedError(report_path_ + ": cannot write"), "eval");
      std::cout << "report written to " << report_path_ << "\n";
    }
    return 0;
  }
  return -1;
}

}  // namespace regolith::clients
