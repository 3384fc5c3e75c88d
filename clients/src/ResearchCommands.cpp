// The research commands (simulate, train, fit, tune, tune-report, eval, data summary, demo): their
// flags. ResearchRuns.cpp runs the one given.
#include "ResearchCommands.h"

#include <fstream>
#include <iostream>

#include "CliOutput.h"
#include "ResearchFlags.h"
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
  simulate_
      ->add_option("--bedrock", sim_.site.bedrock_fraction,
                   "share of the rock area gravel left that is bedrock (exposed slab: a class)")
      ->check(CLI::Range(0.0, 0.99))
      ->capture_default_str();
  simulate_
      ->add_option("--crust", sim_.site.crust_fraction,
                   "share of the sand area that is crust (cemented over sand: a class)")
      ->check(CLI::Range(0.0, 0.99))
      ->capture_default_str();
  simulate_->add_option("--rate-hz", sim_.rover.rate_hz, "log rate of every channel [Hz]")
      ->check(CLI::Range(5.0, 2000.0))
      ->capture_default_str();
  simulate_
      ->add_option("--wheel-rate-hz", sim_.rover.wheel_rate_hz,
                   "rate of the wheel speed, acceleration and effort readings, held on the log "
                   "clock in between [Hz] (0: the log rate)")
      ->check(CLI::Range(0.0, 2000.0))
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
  train_
      ->add_option("--trainer", tc_.training.trainer,
                   "who runs the training steps: native (cnn, lstm, cnn-lstm on raw samples "
                   "with dropout), libtorch (every model), or auto (native where it applies)")
      ->check(oneOf(classifier::kTrainers))
      ->capture_default_str();
  train_
      ->add_option("--training-precision", tc_.training.training_precision,
                   "the native trainer's conv products: fp32, or bf16 (BF16 operands, FP32 "
                   "sums; needs AVX-512 BF16)")
      ->check(oneOf(classifier::kTrainingPrecisions))
      ->capture_default_str();
  addModelFlags(train_, tc_.model, train_spectrogram_);
  addAugmentFlags(train_, tc_.training);
  train_->add_option("--gradient-clip", tc_.training.gradient_clip, "max gradient norm (0: off)")
      ->capture_default_str();
  train_->add_flag("--no-temperature", no_temperature_, "skip temperature scaling on validation");
  train_->add_flag("--last-epoch", last_epoch_,
                   "keep the last epoch's weights, not the best validation epoch's (validation "
                   "then serves the temperature alone)");
  addWeightChoiceFlags(train_, tc_.training);
  train_
      ->add_option("--temperature-prior", tc_.training.temperature_prior_sigma,
                   "the temperature's prior: log T ~ N(0, SIGMA^2) against the validation NLL "
                   "counted once per split unit (0: a maximum-likelihood fit)")
      ->check(CLI::NonNegativeNumber)
      ->capture_default_str();
  train_->add_flag("--no-class-weights", no_class_weights_, "unweighted loss");
  train_
      ->add_option("--class-weight-power", tc_.training.class_weight_power,
                   "each class weighs (inverse class frequency)^P in the loss: 1 the inverse "
                   "frequency, 0.5 its square root, 0 unweighted")
      ->check(CLI::Range(0.0, 1.0))
      ->capture_default_str();
  train_->add_option("--mc-samples", tc_.model.mc_samples, "stochastic passes at inference")
      ->capture_default_str();
  addNoveltyFlag(train_, tc_.novelty_false_alarm)->capture_default_str();
  // The recommended default (README, "Choosing the defaults"); the library's TrainingJob keeps
  // it off, so tune's and fit's study runs are the networks their validation part judged.
  tc_.retrain_on_validation = true;
  train_
      ->add_flag("--retrain-on-validation,!--no-retrain-on-validation", tc_.retrain_on_validation,
                 "after the validation part has chosen the epochs, the temperature and the "
                 "novelty quantiles, train again on training + validation, each member for "
                 "its best epoch, keeping them (fit's final fit; about twice the time); on "
                 "by default")
      ->capture_default_str();
  addWindowFlags(train_, tc_.windows, train_seconds_);
  addSplitFlags(train_, tc_.split, split_by_);
  train_->add_flag("--cross-validate", cross_validate_,
                   "train every fold of --folds and report mean ± std");
  addClusterFlags(train_, cluster_flags_);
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
  fit_->add_flag("--hold-out-calibration", fit_cmd_.hold_out_calibration,
                 "retrain on training + half the validation part and fit the temperature and "
                 "novelty threshold on the other half, not the study run's (what each costs: "
                 "README, \"fit's calibration\")");
  fit_->add_option("--inputs", fit_cmd_.train.input_set, "input streams; fused = all")
      ->capture_default_str();
  fit_->add_option("--seed", fit_cmd_.train.training.seed)->capture_default_str();
  fit_->add_option("--epochs", fit_cmd_.train.training.epochs,
                   "the defaults' epochs and the study's largest budget")
      ->capture_default_str();
  addNoveltyFlag(fit_, fit_cmd_.train.novelty_false_alarm)->capture_default_str();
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
  // BOHB compares single networks, as the paper's studies did, not the defaults' ensemble.
  tune_cmd_.train.model.uq_method = "mc-dropout";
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
  addClusterFlags(tune_, cluster_flags_);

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
  eval_ = app.add_subcommand(
      "eval", "evaluate a bundle on its split's test part (or --part) of labelled-csv logs");
  eval_
      ->add_option("--model", model_dir_,
                   "a bundle, or a cross-validation's folder (train --cross-validate --out DIR): "
                   "each fold's bundle on its own fold, the figures per fold and out of fold")
      ->required();
  eval_->add_option("--data", data_path_, "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  eval_->add_option("--root", data_root_, "dataset root, overriding the spec's");
  addSplitFlags(eval_, eval_split_, split_by_);
  eval_->add_option("--json", json_path_, "write metrics as JSON ('-' for stdout)");
  eval_
      ->add_option("--inference-precision", eval_precision_,
                   "run the bundle in fp32, int16 or bf16 instead of its own arithmetic (e.g. "
                   "to check int16 against fp32 on your logs)")
      ->check(oneOf(classifier::kInferencePrecisions));
  eval_
      ->add_option("--part", eval_part_,
                   "the part of the bundle's split to predict: test, or validation or train "
                   "(e.g. reference windows for your own novelty detector)")
      ->check(oneOf(classifier::kSplitParts));
  eval_->add_option("--predictions", predictions_path_,
                    "write one row per window (recording, span, label, probabilities, entropy, "
                    "MI, novelty): CSV for *.csv, JSON Lines otherwise");
  addNoveltyFlag(eval_, eval_false_alarm_,
                 "flag this share of validation windows instead of the bundle's own, from its "
                 "validation quantiles (recomputed for older bundles): no retraining");
  eval_->add_flag("--prediction-vectors", prediction_vectors_,
                  "--predictions also gets each window's network features and terrain "
                  "signature (columns feature_<i> and signature_<channel>_<statistic>)");
  eval_->add_flag("--unseen-from-untrained-logs", unseen_from_untrained_logs_,
                  "also score the unseen classes' windows of the train and validation parts, "
                  "from logs the model has no training window of (with --split-by recording, a "
                  "class with one log has no test windows)");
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
  demo_->add_flag("--view", demo_view_,
                  "then serve the browser ground station on the demo's map until Ctrl-C");
  addViewFlags(demo_, view_flags_);
}

}  // namespace regolith::clients
