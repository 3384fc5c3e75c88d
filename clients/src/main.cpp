// regolith: the ground-station and research CLI.
#include <CLI/CLI.hpp>
#include <fstream>
#include <iostream>
#include <map>

#include "CliOutput.h"
#include "Completion.h"
#include "FleetCommands.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/time/time.h"
#include "regolith/Version.h"
#include "regolith/api/Conversions.h"
#include "regolith/classifier/Dataset.h"
#include "regolith/clients/Demo.h"
#include "regolith/clients/Fit.h"
#include "regolith/clients/MapSelection.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/Predictions.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/RouteReport.h"
#include "regolith/clients/StudyReport.h"
#include "regolith/mapping/Export.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/telemetry/LabelledCsv.h"

namespace {

using regolith::clients::RegolithClient;
using regolith::clients::report;
using regolith::clients::writeJson;
namespace v1 = regolith::v1;

// Window and split flags shared by train, eval and data summary. `split_by` is parsed later.
// Window and step in seconds, resolved against the dataset's clock once the spec is known. The
// defaults are in seconds so that they fit a robot of any rate (README, "Choosing the
// defaults"); a window or step given in samples replaces its default.
struct WindowSeconds {
  double window_s = 2.0, step_s = 0.2;
  CLI::Option* window_samples = nullptr;
  CLI::Option* step_samples = nullptr;
  double window() const { return window_samples && window_samples->count() ? 0 : window_s; }
  double step() const { return step_samples && step_samples->count() ? 0 : step_s; }
};

void addWindowFlags(CLI::App* app, regolith::telemetry::WindowSpec& w, WindowSeconds& seconds) {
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

void addSplitFlags(CLI::App* app, regolith::classifier::SplitOptions& o, std::string& split_by) {
  app->add_option("--split-by", split_by, "blocks or recording (hold out whole logs)")
      ->capture_default_str();
  app->add_option("--block-seconds", o.block_seconds, "split block length [s]")
      ->capture_default_str();
  app->add_option("--folds", o.folds, "K-fold cross-validation over units (0: one 70/30 split)")
      ->capture_default_str();
  app->add_option("--fold", o.fold, "the test fold, in [0, folds)")->capture_default_str();
  app->add_option("--split-seed", o.seed)->capture_default_str();
}

// Plans on a saved GeoTIFF export with no server, answering in the server's shape. Unless the
// pricing was given on the command line, a rehearsal export's own (its REGOLITH_PLANNER_*
// metadata) applies, so the route costs what it cost on the server.
absl::StatusOr<v1::PlanPathResponse> planOffline(const std::string& map_file,
                                                 const v1::PlanPathRequest& req,
                                                 const std::string& planner_name,
                                                 bool pricing_given) {
  auto snapshot = regolith::mapping::readSnapshotGeoTiff(map_file);
  if (!snapshot.ok()) return snapshot.status();
  auto cost = regolith::api::costOptionsOf(req);
  if (!cost.ok()) return cost.status();
  if (!pricing_given) {
    auto metadata = regolith::mapping::readGeoTiffMetadata(map_file);
    if (!metadata.ok()) return metadata.status();
    auto exported = regolith::api::pricingOfExport(*metadata);
    if (!exported.ok()) {
      return absl::InvalidArgumentError(absl::StrCat(map_file, ": ", exported.status().message()));
    }
    if (*exported) {
      *cost = **exported;
      std::cerr << absl::StrFormat(
          "pricing from the export: risk weight %g, CVaR %g, unknown cells %s, novel cells %s\n",
          cost->risk_weight, cost->cvar_alpha, regolith::planner::policyName(cost->unknown_cells),
          regolith::planner::policyName(cost->novel_cells));
    }
  }
  auto field = regolith::planner::CostField::build(*snapshot, *cost);
  if (!field.ok()) return field.status();
  regolith::planner::PlanRequest plan;
  plan.start = {req.start().x_m(), req.start().y_m()};
  plan.goal = {req.goal().x_m(), req.goal().y_m()};
  auto kind = regolith::planner::plannerFromName(planner_name);
  if (!kind.ok()) return kind.status();
  plan.planner = *kind;
  plan.time_budget_s = req.time_budget_s();
  auto route = regolith::planner::planRoute(*field, plan);
  if (!route.ok()) return route.status();
  v1::PlanPathResponse out;
  regolith::api::routeToProto(*route, (*snapshot)->frame(), (*snapshot)->version(), &out);
  return out;
}

absl::StatusOr<v1::Planner> protoPlanner(const std::string& name) {
  auto kind = regolith::planner::plannerFromName(name);
  if (!kind.ok()) return kind.status();
  return regolith::api::protoPlanner(*kind);
}

}  // namespace

int main(int argc, char** argv) {
  CLI::App app{"Regolith: uncertainty-aware terrain advisory for planetary rovers"};
  app.require_subcommand(1);
  app.fallthrough();  // `regolith info --config FILE`: the app's flags after a command too
  std::string server, json_path;
  regolith::clients::ConnectionOptions connection;
  bool server_given = false;
  if (auto s = regolith::clients::connectionDefaults(argc, argv, server, connection, &server_given);
      !s.ok()) {
    std::cerr << "regolith: " << s.message() << "\n";
    return 2;
  }
  app.set_version_flag("--version", std::string("regolith ") + REGOLITH_VERSION);
  std::string client_config;
  app.add_option("--config", client_config,
                 "client YAML config (server, token, tls_ca, tls_cert, tls_key); also "
                 "$REGOLITH_CONFIG");

  // simulate
  regolith::clients::SimulateOptions sim;
  sim.out_dir = "sim-out";
  auto* simulate = app.add_subcommand(
      "simulate", "write a simulated site (site.tif) and labelled logs (logs/*.csv)");
  simulate->add_option("--out", sim.out_dir, "output folder")->capture_default_str();
  simulate
      ->add_option("--gravel", sim.site.gravel_fraction,
                   "share of the rock area that is gravel (a third class; leave it out of the "
                   "spec's classes to keep it as unseen terrain)")
      ->capture_default_str();
  simulate->add_option("--rate-hz", sim.rover.rate_hz, "log rate of every channel [Hz]")
      ->check(CLI::Range(5.0, 2000.0))
      ->capture_default_str();
  simulate->add_option("--speed", sim.rover.cruise_speed_m_s, "cruise speed [m/s]")
      ->check(CLI::Range(0.05, 5.0))
      ->capture_default_str();
  simulate->add_option("--noise", sim.rover.noise_scale, "sensor noise scale")
      ->capture_default_str();
  simulate
      ->add_option("--stops-per-min", sim.rover.random_stops_per_min, "random stops while driving")
      ->capture_default_str();
  simulate->add_option("--traverses", sim.traverses, "number of logs")->capture_default_str();
  simulate->add_option("--waypoints", sim.waypoints_per_traverse, "waypoints per traverse")
      ->capture_default_str();
  simulate->add_option("--site-seed", sim.site.seed, "site layout seed")->capture_default_str();
  simulate->add_option("--seed", sim.rover.seed, "rover and noise seed")->capture_default_str();
  simulate->add_option("--width", sim.site.width_m, "site width [m]")->capture_default_str();
  simulate->add_option("--height", sim.site.height_m, "site height [m]")->capture_default_str();

  // train
  regolith::clients::TrainCommand tc;
  auto* train = app.add_subcommand("train", "train a model bundle on labelled-csv logs");
  train->add_option("--data", tc.data, "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  train->add_option("--root", tc.root, "dataset root, overriding the spec's");
  train->add_option("--out", tc.out_dir, "bundle folder to write")->required();
  train->add_option("--inputs", tc.input_set, "input streams, e.g. imu or imu,joints; fused = all")
      ->capture_default_str();
  train->add_option("--epochs", tc.training.epochs)->capture_default_str();
  train->add_option("--batch-size", tc.training.batch_size)->capture_default_str();
  train->add_option("--lr", tc.training.learning_rate, "Adam learning rate")->capture_default_str();
  train->add_option("--patience", tc.training.patience, "early-stopping patience [epochs]")
      ->capture_default_str();
  train->add_flag("--cosine-lr,!--constant-lr", tc.training.cosine_schedule,
                  "anneal the learning rate to 1/100 of --lr over --epochs (cosine; the "
                  "default), or keep it constant");
  train->add_option("--seed", tc.training.seed)->capture_default_str();
  train->add_option("--threads", tc.training.threads, "LibTorch threads (0: default)")
      ->capture_default_str();
  train->add_option("--filters", tc.model.filters, "conv filters per block")
      ->delimiter(',')
      ->capture_default_str();
  train->add_option("--kernels", tc.model.kernels, "conv kernel per block")
      ->delimiter(',')
      ->capture_default_str();
  train->add_option("--pool", tc.model.pool, "max-pool size")->capture_default_str();
  train->add_option("--head", tc.model.head, "cnn classifier input: gap or flatten")
      ->capture_default_str();
  train
      ->add_option("--dropout-at", tc.model.dropout_at,
                   "conv-block dropout: block (after each pool) or conv (the paper's)")
      ->capture_default_str();
  train->add_option("--dropout", tc.model.dropout)->capture_default_str();
  train->add_option("--arch", tc.model.architecture, "cnn, lstm, cnn-lstm, fcn, resnet, encoder")
      ->capture_default_str();
  train->add_option("--uq", tc.model.uq_method, "none, mc-dropout, dropconnect, flipout, ensemble")
      ->capture_default_str();
  train->add_option("--lstm-units", tc.model.lstm_units, "LSTM units per layer (lstm, cnn-lstm)")
      ->delimiter(',')
      ->capture_default_str();
  train->add_option("--members", tc.model.ensemble_members, "ensemble members")
      ->capture_default_str();
  train
      ->add_option("--member-uq", tc.model.member_uq,
                   "ensemble members' own method: none or mc-dropout (E x M passes)")
      ->capture_default_str();
  train->add_option("--prior-sigma", tc.model.prior_sigma, "Flipout weight prior N(0, sigma^2)")
      ->capture_default_str();
  train->add_option("--gradient-clip", tc.training.gradient_clip, "max gradient norm (0: off)")
      ->capture_default_str();
  bool no_temperature = false;
  train->add_flag("--no-temperature", no_temperature, "skip temperature scaling on validation");
  bool no_class_weights = false;
  train->add_flag("--no-class-weights", no_class_weights, "unweighted loss");
  train->add_option("--mc-samples", tc.model.mc_samples, "stochastic passes at inference")
      ->capture_default_str();
  std::string split_by = "blocks";
  WindowSeconds train_seconds;
  addWindowFlags(train, tc.windows, train_seconds);
  addSplitFlags(train, tc.split, split_by);
  bool cross_validate = false;
  train->add_flag("--cross-validate", cross_validate,
                  "train every fold of --folds and report mean ± std");
  train->add_option("--json", json_path, "write the test metrics as JSON ('-' for stdout)");

  // fit: defaults, BOHB within a wall-clock budget, retrain, calibrate, test once
  regolith::clients::FitCommand fit_cmd;
  std::string fit_budget = "20m";
  auto* fit = app.add_subcommand(
      "fit",
      "the paper's method in one command: BOHB within a budget, never worse than the defaults");
  fit->add_option("--data", fit_cmd.train.data,
                  "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  fit->add_option("--root", fit_cmd.train.root, "dataset root, overriding the spec's");
  fit->add_option("--out", fit_cmd.train.out_dir, "bundle folder to write (report, study inside)")
      ->required();
  fit->add_option("--budget", fit_budget, "wall-clock budget, e.g. 20m, 90s, 1h30m")
      ->capture_default_str();
  fit->add_option("--workers", fit_cmd.workers, "parallel study runs")->capture_default_str();
  fit->add_option("--inputs", fit_cmd.train.input_set, "input streams; fused = all")
      ->capture_default_str();
  fit->add_option("--seed", fit_cmd.train.training.seed)->capture_default_str();
  fit->add_option("--epochs", fit_cmd.train.training.epochs,
                  "the defaults' epochs and the study's largest budget")
      ->capture_default_str();
  WindowSeconds fit_seconds;
  addWindowFlags(fit, fit_cmd.train.windows, fit_seconds);
  addSplitFlags(fit, fit_cmd.train.split, split_by);
  fit->add_option("--json", json_path, "write fit.json here too ('-' for stdout)");

  // tune
  regolith::clients::TuneCommand tune_cmd;
  std::string tune_method = "bohb";
  bool print_schedule = false;
  auto* tune =
      app.add_subcommand("tune", "BOHB / Hyperband / random search over the paper's space");
  tune->add_flag("--print-schedule", print_schedule,
                 "print the brackets and total epochs, train nothing");
  tune->add_option("--data", tune_cmd.train.data,
                   "dataset spec (YAML), or a folder with dataset.yaml");
  tune->add_option("--root", tune_cmd.train.root, "dataset root, overriding the spec's");
  tune->add_option("--out", tune_cmd.study.out_dir,
                   "study folder (runs.jsonl, bundles/, incumbent/)");
  tune->add_option("--inputs", tune_cmd.train.input_set)->capture_default_str();
  tune->add_option("--arch", tune_cmd.train.model.architecture)->capture_default_str();
  tune->add_option("--uq", tune_cmd.train.model.uq_method)->capture_default_str();
  tune->add_option("--mc-samples", tune_cmd.train.model.mc_samples)->capture_default_str();
  tune->add_option("--members", tune_cmd.train.model.ensemble_members)->capture_default_str();
  tune->add_option("--method", tune_method, "bohb, hyperband or random")->capture_default_str();
  tune->add_option("--min-budget", tune_cmd.study.min_budget, "epochs")->capture_default_str();
  tune->add_option("--max-budget", tune_cmd.study.max_budget, "epochs")->capture_default_str();
  tune->add_option("--eta", tune_cmd.study.eta)->capture_default_str();
  tune->add_option("--iterations", tune_cmd.study.iterations, "Hyperband iterations (brackets run)")
      ->capture_default_str();
  tune->add_option("--workers", tune_cmd.study.workers, "parallel evaluations (threads)")
      ->capture_default_str();
  tune->add_option("--seed", tune_cmd.study.seed)->capture_default_str();
  tune->add_option("--lr", tune_cmd.train.training.learning_rate, "Adam learning rate unless tuned")
      ->capture_default_str();
  tune->add_option("--space", tune_cmd.space_yaml, "YAML overriding the search space");
  tune->add_option("--json", json_path, "write the study summary as JSON ('-' for stdout)");
  WindowSeconds tune_seconds;
  addWindowFlags(tune, tune_cmd.train.windows, tune_seconds);
  addSplitFlags(tune, tune_cmd.train.split, split_by);

  std::string grid_yaml;
  tune->add_option(
      "--grid", grid_yaml,
      "study grid YAML (inputs x uq x architectures x sequences): one study each, then a report");
  auto* tune_report =
      app.add_subcommand("tune-report", "candidate table and figures over finished studies");
  std::string studies_dir;
  tune_report->add_option("--studies", studies_dir, "a study folder or a folder of studies")
      ->required();
  tune_report->add_option("--json", json_path, "write the report as JSON ('-' for stdout)");

  // eval
  std::string model_dir, data_path, data_root;
  regolith::classifier::SplitOptions eval_split;
  auto* eval =
      app.add_subcommand("eval", "evaluate a bundle on the test part of labelled-csv logs");
  eval->add_option("--model", model_dir)->required();
  eval->add_option("--data", data_path, "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  eval->add_option("--root", data_root, "dataset root, overriding the spec's");
  addSplitFlags(eval, eval_split, split_by);
  eval->add_option("--json", json_path, "write metrics as JSON ('-' for stdout)");
  std::string predictions_path;
  eval->add_option("--predictions", predictions_path,
                   "write one row per test window (recording, span, label, probabilities, "
                   "entropy, MI): CSV for *.csv, JSON Lines otherwise");
  std::string report_path;
  eval->add_option("--report", report_path,
                   "write an HTML report (confusion matrix, reliability diagram, entropy plots)");

  // replay
  std::string log_path, rover_id = "rover-1";
  double speed = 0;
  int chunk_samples = 50;
  auto* replay = app.add_subcommand(
      "replay", "stream a labelled-csv log to the server and print the estimates");
  replay->add_option("--log", log_path)->required();
  replay->add_option("--rover-id", rover_id)->capture_default_str();
  replay->add_option("--speed", speed, "1 = real time, 0 = as fast as possible")
      ->capture_default_str();
  replay->add_option("--chunk", chunk_samples, "samples per chunk")->capture_default_str();
  replay->add_option("--json", json_path, "write the estimates as JSON");

  // map get / export
  auto* map = app.add_subcommand("map", "read or export the server's map");
  map->require_subcommand(1);
  auto* map_get = map->add_subcommand("get", "print a summary of the map's layers");
  auto* map_export = map->add_subcommand("export", "export the map to a file");
  std::string format = "geotiff", out_path;
  map_export
      ->add_option("--format", format,
                   "geotiff, cog, png, png-cost, png-entropy, octomap (ColorOcTree by class), "
                   "octomap-cost, or terrain-octree (class evidence per node)")
      ->capture_default_str();
  map_export->add_option("--out", out_path)->required();
  std::string compression = "deflate";
  unsigned compression_level = 0;
  map_export
      ->add_option("--compression", compression,
                   "GeoTIFF / COG tile codec: deflate (opens everywhere), zstd (several times "
                   "faster to write), lzw or none")
      ->capture_default_str();
  map_export->add_option("--compression-level", compression_level,
                         "DEFLATE 1-12, ZSTD 1-22; 0 = the fastest");
  map_get->add_option("--json", json_path, "write the layers as JSON");
  std::vector<double> region_values;
  std::vector<std::string> layer_names;
  for (auto* command : {map_get, map_export}) {
    command
        ->add_option("--region", region_values,
                     "MIN_X,MIN_Y,MAX_X,MAX_Y in map metres (default: the whole map)")
        ->delimiter(',');
    command
        ->add_option("--layers", layer_names,
                     "comma-separated layers (GeoTIFF / COG exports, map get): " +
                         regolith::clients::layerNames())
        ->delimiter(',');
  }
  std::string snapshot_name;
  bool overwrite = false;
  map_get->add_option("--snapshot", snapshot_name, "read a saved snapshot instead of the live map");
  map_export->add_option("--snapshot", snapshot_name,
                         "export a saved snapshot instead of the live map");
  auto* map_save =
      map->add_subcommand("save", "save the live map as a named snapshot (server --data-dir)");
  map_save->add_option("name", snapshot_name, "1-64 of [A-Za-z0-9._-]")->required();
  map_save->add_flag("--overwrite", overwrite, "replace a snapshot of that name");
  auto* map_snapshots = map->add_subcommand("snapshots", "list the server's named snapshots");
  map_snapshots->add_option("--json", json_path, "write the list as JSON");

  // plan
  std::vector<double> from, to;
  double risk = 0, seconds = 1;
  std::string planner_name = "informed-rrt*";
  auto* plan = app.add_subcommand("plan", "plan a route over the server's map");
  bool geographic = false;
  plan->add_option("--from", from, "start x,y [m] (lat,lon [deg] with --geographic)")
      ->expected(2)
      ->delimiter(',')
      ->required();
  plan->add_option("--to", to, "goal x,y [m] (lat,lon [deg] with --geographic)")
      ->expected(2)
      ->delimiter(',')
      ->required();
  plan->add_flag("--geographic", geographic,
                 "--from and --to are latitude,longitude on the map's body");
  plan->add_option("--risk-weight", risk, "lambda: cost per metre of full uncertainty")
      ->capture_default_str();
  plan->add_option(
          "--planner", planner_name,
          "one of: rrt*, informed-rrt*, bit*, prm*, rrt-connect, abit*, ait*, lazy-prm*, fmt*")
      ->capture_default_str();
  plan->add_option("--time", seconds, "planning time budget [s]")->capture_default_str();
  plan->add_option("--json", json_path, "write the route report as JSON");
  std::string map_file, geojson_path, unknown_policy = "prior";
  double cvar_alpha = 0;
  plan->add_option("--cvar", cvar_alpha,
                   "price cells by CVaR at this level (0, 1] instead of the mean")
      ->capture_default_str();
  plan->add_option("--map", map_file,
                   "plan offline on a GeoTIFF map export instead of asking a server");
  plan->add_option("--geojson", geojson_path, "write the route as GeoJSON (longitude, latitude)");
  std::vector<double> risk_sweep;
  plan->add_option("--risk-weights", risk_sweep,
                   "compare routes for several lambdas, e.g. 0,1,5 (server only; same map version)")
      ->delimiter(',');
  plan->add_option("--snapshot", snapshot_name, "plan on a saved snapshot instead of the live map");
  plan->add_option("--unknown", unknown_policy, "never-observed cells: prior or forbidden")
      ->capture_default_str();
  std::string novel_policy = "unknown";
  plan->add_option("--novel", novel_policy,
                   "cells of novel terrain (novelty layer >= 0.5): unknown (priced as never "
                   "observed) or trust (priced from their evidence)")
      ->check(CLI::IsMember({"unknown", "trust"}))
      ->capture_default_str();
  bool route_cost = false;
  map_export->add_flag("--route-cost", route_cost,
                       "GeoTIFF / COG: add the planner's cost per metre (band planner_cost_per_m) "
                       "priced by --risk-weight, --cvar, --unknown and --novel, for rehearsal");
  map_export->add_option("--risk-weight", risk, "with --route-cost: lambda");
  map_export->add_option("--cvar", cvar_alpha, "with --route-cost: CVaR level (0, 1]; 0: mean");
  map_export->add_option("--unknown", unknown_policy, "with --route-cost: prior or forbidden")
      ->check(CLI::IsMember({"prior", "forbidden"}));
  map_export->add_option("--novel", novel_policy, "with --route-cost: unknown or trust")
      ->check(CLI::IsMember({"unknown", "trust"}));

  auto* info = app.add_subcommand("info", "server version, model and map frame");
  info->add_option("--json", json_path, "write the server info as JSON ('-': stdout)");

  // data summary
  regolith::telemetry::WindowSpec summary_windows;
  regolith::classifier::SplitOptions summary_split;
  auto* data_cmd = app.add_subcommand("data", "inspect datasets");
  data_cmd->require_subcommand(1);
  auto* data_summary = data_cmd->add_subcommand("summary", "what a dataset spec yields");
  data_summary
      ->add_option("--data", data_path, "dataset spec (YAML), or a folder with dataset.yaml")
      ->required();
  data_summary->add_option("--root", data_root, "dataset root, overriding the spec's");
  WindowSeconds summary_seconds;
  addWindowFlags(data_summary, summary_windows, summary_seconds);
  addSplitFlags(data_summary, summary_split, split_by);
  data_summary->add_option("--json", json_path, "write the summary as JSON ('-' for stdout)");

  regolith::clients::DemoOptions demo_options;
  auto* demo = app.add_subcommand("demo", "run the whole mission path locally and summarise it");
  demo->add_option("--out", demo_options.out_dir, "output folder")->capture_default_str();
  demo->add_option("--model", demo_options.model_dir, "use this bundle instead of training one");
  demo->add_option("--seed", demo_options.seed)->capture_default_str();
  demo->add_option("--epochs", demo_options.epochs)->capture_default_str();

  regolith::clients::FleetCommands fleet(app, server, connection, json_path);
  std::vector<CLI::App*> client_commands = {replay,        map_get, map_export, map_save,
                                            map_snapshots, plan,    info};
  for (auto* sub : fleet.clientCommands()) client_commands.push_back(sub);
  for (auto* sub : client_commands) regolith::clients::addConnectionFlags(sub, server, connection);
  auto* completion = app.add_subcommand("completion", "print a shell completion script");
  std::string completion_shell = "bash";
  completion->add_option("shell", completion_shell, "bash")
      ->check(CLI::IsMember({"bash"}))
      ->capture_default_str();
  fleet.setServerGiven(server_given);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Help and --version exit 0; every usage error exits 2 (see CliOutput.h).
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  if (*completion) {
    std::cout << regolith::clients::bashCompletion(app, "regolith");
    return 0;
  }
  regolith::clients::routeHumanOutput(json_path);
  if (const int rc = fleet.run(); rc >= 0) return rc;
  if (auto by = regolith::classifier::splitByFromName(split_by); by.ok()) {
    tc.split.by = eval_split.by = summary_split.by = fit_cmd.train.split.by = *by;
  } else {
    return report(by.status(), "--split-by");
  }

  // --window-s / --step-s: samples at the dataset's own clock, read from its spec.
  const auto inSeconds = [](const std::string& data, const std::string& root,
                            regolith::telemetry::WindowSpec& windows,
                            const WindowSeconds& seconds) -> absl::Status {
    if (data.empty() || (seconds.window() <= 0 && seconds.step() <= 0)) return absl::OkStatus();
    auto spec = regolith::classifier::resolveDatasetSpec(data, root);
    if (!spec.ok()) return spec.status();
    auto resolved = regolith::telemetry::windowsFromSeconds(windows, seconds.window(),
                                                            seconds.step(), spec->rate_hz);
    if (!resolved.ok()) return resolved.status();
    windows = *resolved;
    return absl::OkStatus();
  };
  if (auto s = inSeconds(tc.data, tc.root, tc.windows, train_seconds); !s.ok())
    return report(s, "train");
  if (auto s =
          inSeconds(tune_cmd.train.data, tune_cmd.train.root, tune_cmd.train.windows, tune_seconds);
      !s.ok())
    return report(s, "tune");
  if (auto s = inSeconds(data_path, data_root, summary_windows, summary_seconds); !s.ok())
    return report(s, "data summary");
  if (auto s =
          inSeconds(fit_cmd.train.data, fit_cmd.train.root, fit_cmd.train.windows, fit_seconds);
      !s.ok())
    return report(s, "fit");
  tc.training.fit_temperature = !no_temperature;
  tc.training.class_weighting = !no_class_weights;

  if (*simulate) {
    auto r = regolith::clients::simulate(sim, std::cout);
    if (!r.ok()) return report(r.status(), "simulate");
    std::cout << absl::StrFormat("wrote %d logs (%d samples) and %s\n", r->logs.size(), r->samples,
                                 r->ground_truth);
    return 0;
  }
  if (*tune) {
    auto method = regolith::tuning::methodFromName(tune_method);
    if (!method.ok()) return report(method.status(), "--method");
    tune_cmd.study.method = *method;
    tune_cmd.train.split.by = tc.split.by;
    if (print_schedule) {
      auto text =
          regolith::clients::scheduleText(tune_cmd.study.min_budget, tune_cmd.study.max_budget,
                                          tune_cmd.study.eta, tune_cmd.study.iterations);
      if (!text.ok()) return report(text.status(), "tune");
      std::cout << *text;
      return 0;
    }
    if (tune_cmd.train.data.empty() || tune_cmd.study.out_dir.empty()) {
      return report(
          absl::InvalidArgumentError("--data and --out are required (or --print-schedule)"),
          "tune");
    }
    auto summary = grid_yaml.empty() ? regolith::clients::tune(tune_cmd, std::cout)
                                     : regolith::clients::tuneGrid(tune_cmd, grid_yaml, std::cout);
    if (!summary.ok()) return report(summary.status(), "tune");
    writeJson(json_path, *summary);
    return 0;
  }
  if (*fit) {
    auto budget = regolith::clients::parseDuration(fit_budget);
    if (!budget.ok()) return report(budget.status(), "fit");
    fit_cmd.budget_s = *budget;
    auto r = regolith::clients::fit(fit_cmd, std::cout);
    if (!r.ok()) return report(r.status(), "fit");
    writeJson(json_path, *r);
    return 0;
  }
  if (*tune_report) {
    auto r = regolith::clients::writeStudyReport(studies_dir);
    if (!r.ok()) return report(r.status(), "tune-report");
    std::cout << "report: " << studies_dir << "/report.html (" << (*r)["candidates"]
              << " candidates, " << (*r)["selected"] << " selected)\n";
    writeJson(json_path, *r);
    return 0;
  }
  if (*train && cross_validate) {
    auto cv = regolith::clients::crossValidate(tc, std::cout);
    if (!cv.ok()) return report(cv.status(), "train");
    writeJson(json_path, *cv);
    return 0;
  }
  if (*train) {
    auto r = regolith::clients::train(tc, std::cout);
    if (!r.ok()) return report(r.status(), "train");
    std::cout << "test part (" << regolith::classifier::splitByName(tc.split.by) << " split"
              << (tc.split.folds > 1 ? ", fold " + std::to_string(tc.split.fold) + " of " +
                                           std::to_string(tc.split.folds)
                                     : "")
              << ", seed " << tc.split.seed << "):\n";
    regolith::clients::printMetrics(std::cout, r->test, r->class_names);
    std::cout << "bundle written to " << tc.out_dir << "\n";
    writeJson(json_path, regolith::clients::metricsJson(r->test, r->class_names));
    return 0;
  }
  if (*eval) {
    auto m = regolith::clients::evaluate(model_dir, data_path, data_root, eval_split);
    if (!m.ok()) return report(m.status(), "eval");
    if (!predictions_path.empty()) {
      if (auto s = regolith::clients::writePredictions(predictions_path, *m); !s.ok())
        return report(s, "eval");
    }
    regolith::clients::printMetrics(std::cout, m->metrics, m->class_names);
    auto j = regolith::clients::metricsJson(m->metrics, m->class_names);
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
      j["unseen_terrain"] = regolith::clients::unseenJson(u);
    }
    writeJson(json_path, j);
    if (!report_path.empty()) {
      std::ofstream html(report_path);
      html << regolith::clients::evalReportHtml("Regolith evaluation: " + model_dir, m->metrics,
                                                m->class_names, m->windows);
      if (!html) return report(absl::PermissionDeniedError(report_path + ": cannot write"), "eval");
      std::cout << "report written to " << report_path << "\n";
    }
    return 0;
  }
  if (*demo) return regolith::clients::runDemo(demo_options);
  if (*data_summary) {
    auto j = regolith::clients::summariseDataset(data_path, data_root, summary_windows,
                                                 summary_split, std::cout);
    if (!j.ok()) return report(j.status(), "data summary");
    writeJson(json_path, *j);
    return 0;
  }

  RegolithClient client(server, connection);
  if (*info) {
    auto i = client.info();
    if (!i.ok()) return report(i.status(), "info");
    std::cout << "server " << i->version() << "\nmodel  " << i->model().name() << " = "
              << i->model().model_id() << " (" << i->model().architecture() << ", "
              << i->model().uq_method() << ", window " << i->model().window_samples() << " @ "
              << i->model().sample_rate_hz() << " Hz, M = " << i->model().mc_samples() << ")\n";
    // The proto map has no order: sorted, so every call prints the same lines.
    const std::map<std::string, double> metrics(i->model().metrics().begin(),
                                                i->model().metrics().end());
    for (const auto& [k, v] : metrics) std::cout << "  " << k << " = " << v << "\n";
    std::cout << "map    frame " << i->map().frame_name() << ", " << i->map().geometry().columns()
              << " x " << i->map().geometry().rows() << " cells of "
              << i->map().geometry().resolution_m() << " m, version " << i->map().version() << ", "
              << i->map().observed_cells() << " observed cells\n";
    if (auto h = client.health(); h.ok()) {
      std::cout << "health " << grpc::health::v1::HealthCheckResponse::ServingStatus_Name(*h)
                << "\n";
    }
    if (auto services = client.listServices(); services.ok()) {
      std::cout << "services";
      for (const auto& name : *services) std::cout << " " << name;
      std::cout << "\n";
    }
    writeJson(json_path, regolith::clients::protoToJson(*i));
    return 0;
  }
  if (*replay) {
    auto info_r = client.info();
    if (!info_r.ok()) return report(info_r.status(), "replay");
    const auto& names = info_r->model().class_names();
    auto log = regolith::telemetry::readLabelledCsv(log_path, {names.begin(), names.end()});
    if (!log.ok()) return report(log.status(), "replay");
    const int wheels =
        info_r->model().wheel_count() > 0 ? static_cast<int>(info_r->model().wheel_count()) : 4;
    auto chunks = regolith::clients::chunksFromRecording(*log, rover_id, wheels, chunk_samples);
    if (!chunks.ok()) return report(chunks.status(), "replay");
    nlohmann::json all = nlohmann::json::array();
    auto estimates = client.stream(*chunks, {speed}, [&](const v1::TerrainEstimate& e) {
      if (e.idle()) {  // standing still: not classified (TerrainEstimate.idle)
        std::cout << absl::StrFormat("window %4d  t %8.2f s  (%7.2f, %7.2f) m  idle\n",
                                     e.window_index(), e.span().end_ns() * 1e-9, e.position().x_m(),
                                     e.position().y_m());
        all.push_back({{"window_index", e.window_index()},
                       {"start_ns", e.span().start_ns()},
                       {"end_ns", e.span().end_ns()},
                       {"x_m", e.position().x_m()},
                       {"y_m", e.position().y_m()},
                       {"idle", true}});
        return;
      }
      std::cout << absl::StrFormat(
          "window %4d  t %8.2f s  (%7.2f, %7.2f) m  %-6s p=%.2f  H=%.3f  MI=%.4f  cells %d\n",
          e.window_index(), e.span().end_ns() * 1e-9, e.position().x_m(), e.position().y_m(),
          e.predicted_class_name(), e.class_probabilities(static_cast<int>(e.predicted_class())),
          e.predictive_entropy_nats(), e.mutual_information_nats(), e.fused_cells());
      all.push_back({{"window_index", e.window_index()},
                     {"start_ns", e.span().start_ns()},
                     {"end_ns", e.span().end_ns()},
                     {"x_m", e.position().x_m()},
                     {"y_m", e.position().y_m()},
                     {"predicted_class", e.predicted_class_name()},
                     {"class_probabilities", std::vector<float>(e.class_probabilities().begin(),
                                                                e.class_probabilities().end())},
                     {"predictive_entropy_nats", e.predictive_entropy_nats()},
                     {"mutual_information_nats", e.mutual_information_nats()},
                     {"idle", false}});
    });
    if (!estimates.ok()) return report(estimates.status(), "replay");
    std::cout << estimates->size() << " estimates\n";
    writeJson(json_path, all);
    return 0;
  }
  if (*map_save) {
    auto saved = client.saveSnapshot(snapshot_name, overwrite);
    if (!saved.ok()) return report(saved.status(), "map save");
    std::cout << absl::StrFormat("saved snapshot %s: map version %d, %d observed cells, %d bytes\n",
                                 saved->name(), saved->map_version(), saved->observed_cells(),
                                 saved->size_bytes());
    return 0;
  }
  if (*map_snapshots) {
    auto list = client.listSnapshots();
    if (!list.ok()) return report(list.status(), "map snapshots");
    nlohmann::json j = nlohmann::json::array();
    std::cout << absl::StrFormat("%-24s %8s %14s %12s %s\n", "name", "version", "observed cells",
                                 "bytes", "saved (UTC)");
    for (const auto& e : list->snapshots()) {
      const auto when = absl::FormatTime(
          "%Y-%m-%d %H:%M:%S", absl::FromUnixMillis(e.saved_unix_ms()), absl::UTCTimeZone());
      std::cout << absl::StrFormat("%-24s %8d %14d %12d %s\n", e.name(), e.map_version(),
                                   e.observed_cells(), e.size_bytes(), when);
      j.push_back({{"name", e.name()},
                   {"map_version", e.map_version()},
                   {"observed_cells", e.observed_cells()},
                   {"size_bytes", e.size_bytes()},
                   {"saved_unix_ms", e.saved_unix_ms()}});
    }
    writeJson(json_path, j);
    return 0;
  }
  const auto selection = [&](auto& req) -> absl::Status {
    auto region = regolith::clients::regionFromValues(region_values);
    if (!region.ok()) return region.status();
    *req.mutable_region() = *region;
    auto layers = regolith::clients::layersFromNames(layer_names);
    if (!layers.ok()) return layers.status();
    for (auto l : *layers) req.add_layers(l);
    return absl::OkStatus();
  };
  if (*map_get) {
    v1::GetMapRequest req;
    req.set_snapshot(snapshot_name);
    if (auto s = selection(req); !s.ok()) return report(s, "map get");
    if (req.layers().empty()) {
      for (auto l : {v1::MAP_LAYER_COST, v1::MAP_LAYER_ENTROPY, v1::MAP_LAYER_OBSERVATION_COUNT})
        req.add_layers(l);
    }
    auto m = client.getMap(req);
    if (!m.ok()) return report(m.status(), "map get");
    std::cout << absl::StrFormat(
        "map version %d, frame %s, %d x %d cells of %.2f m from (%.1f, %.1f) m\n", m->map_version(),
        m->frame_name(), m->geometry().columns(), m->geometry().rows(),
        m->geometry().resolution_m(), m->geometry().min_x_m(), m->geometry().min_y_m());
    nlohmann::json j = {{"map_version", m->map_version()}, {"layers", nlohmann::json::object()}};
    for (const auto& layer : m->layers()) {
      double sum = 0, lo = INFINITY, hi = -INFINITY;
      int n = 0;
      for (float v : layer.values()) {
        if (std::isnan(v)) continue;
        sum += v, lo = std::min<double>(lo, v), hi = std::max<double>(hi, v), ++n;
      }
      std::cout << absl::StrFormat("  %-18s %8d valid cells  mean %.3f  min %.3f  max %.3f\n",
                                   layer.name(), n, n ? sum / n : 0.0, n ? lo : 0.0, n ? hi : 0.0);
      j["layers"][layer.name()] = {{"valid_cells", n}, {"mean", n ? sum / n : 0.0}};
    }
    writeJson(json_path, j);
    return 0;
  }
  if (*map_export) {
    v1::ExportMapRequest req;
    req.set_snapshot(snapshot_name);
    if (auto s = selection(req); !s.ok()) return report(s, "map export");
    const std::map<std::string, v1::ExportFormat> formats = {
        {"geotiff", v1::EXPORT_FORMAT_GEOTIFF},
        {"cog", v1::EXPORT_FORMAT_COG},
        {"png", v1::EXPORT_FORMAT_PNG},
        {"png-cost", v1::EXPORT_FORMAT_PNG_COST},
        {"png-entropy", v1::EXPORT_FORMAT_PNG_ENTROPY},
        {"octomap", v1::EXPORT_FORMAT_OCTOMAP},
        {"octomap-cost", v1::EXPORT_FORMAT_OCTOMAP_COST},
        {"terrain-octree", v1::EXPORT_FORMAT_TERRAIN_OCTREE}};
    const auto f = formats.find(format);
    if (f == formats.end()) {
      return report(absl::InvalidArgumentError(
                        "--format must be geotiff, cog, png, png-cost, png-entropy, octomap, "
                        "octomap-cost or terrain-octree"),
                    "map export");
    }
    req.set_format(f->second);
    const auto codec = regolith::mapping::parseTiffCompression(compression);
    if (!codec.ok()) {
      return report(
          absl::InvalidArgumentError(absl::StrCat("--compression: ", codec.status().message())),
          "map export");
    }
    req.set_compression(regolith::api::protoCompression(*codec));
    req.set_compression_level(compression_level);
    if (route_cost) {
      auto* pricing = req.mutable_pricing();
      pricing->set_risk_weight(risk);
      pricing->set_cvar_alpha(cvar_alpha);
      // CLI11 checked the names (IsMember).
      pricing->set_unknown_cells(regolith::api::protoUnknownCells(
          *regolith::planner::unknownCellPolicyFromName(unknown_policy)));
      pricing->set_novel_cells(regolith::api::protoNovelCells(
          *regolith::planner::novelCellPolicyFromName(novel_policy)));
    }
    auto bytes = client.exportMap(req, out_path, [](std::uint64_t got, std::uint64_t total) {
      std::cerr << absl::StrFormat("\r  %d / %d bytes", got, total);
    });
    std::cerr << "\n";
    if (!bytes.ok()) return report(bytes.status(), "map export");
    std::cout << "wrote " << out_path << " (" << *bytes << " bytes)\n";
    return 0;
  }
  if (*plan) {
    if (geographic) {
      // The map frame comes from the export itself, or from the server.
      std::string wkt;
      if (!map_file.empty()) {
        auto raster = regolith::mapping::readGeoTiff(map_file);
        if (!raster.ok()) return report(raster.status(), "plan");
        wkt = raster->crs_wkt;
      } else {
        auto i = client.info();
        if (!i.ok()) return report(i.status(), "plan");
        wkt = i->map().crs_wkt();
      }
      auto frame = regolith::mapping::GeoFrame::fromCrs("map", wkt);
      if (!frame.ok()) return report(frame.status(), "plan");
      for (auto* p : {&from, &to}) {
        auto xy = frame->toMap({(*p)[0], (*p)[1]});
        if (!xy.ok()) return report(xy.status(), "plan");
        *p = {xy->x(), xy->y()};
      }
    }
    v1::PlanPathRequest req;
    req.mutable_start()->set_x_m(from[0]);
    req.mutable_start()->set_y_m(from[1]);
    req.mutable_goal()->set_x_m(to[0]);
    req.mutable_goal()->set_y_m(to[1]);
    req.set_risk_weight(risk);
    req.set_cvar_alpha(cvar_alpha);
    req.set_snapshot(snapshot_name);
    req.set_time_budget_s(seconds);
    auto p = protoPlanner(planner_name);
    if (!p.ok()) return report(p.status(), "plan");
    req.set_planner(*p);
    const auto unknown = regolith::planner::unknownCellPolicyFromName(unknown_policy);
    const auto novel = regolith::planner::novelCellPolicyFromName(novel_policy);
    if (!unknown || !novel) {
      return report(absl::InvalidArgumentError(
                        "--unknown must be prior or forbidden, --novel unknown or trust"),
                    "plan");
    }
    req.set_unknown_cells(regolith::api::protoUnknownCells(*unknown));
    req.set_novel_cells(regolith::api::protoNovelCells(*novel));
    if (!risk_sweep.empty()) {
      if (!map_file.empty()) {
        return report(absl::InvalidArgumentError("--risk-weights asks the server; drop --map"),
                      "plan");
      }
      v1::PlanRoutesRequest sweep;
      *sweep.mutable_base() = req;
      for (double w : risk_sweep) sweep.add_risk_weights(w);
      auto routes = client.planRoutes(sweep, seconds * static_cast<double>(risk_sweep.size()) + 30);
      if (!routes.ok()) return report(routes.status(), "plan");
      std::cout << absl::StrFormat("%8s %9s %9s %8s %8s %8s %9s %6s\n", "lambda", "length m",
                                   "cost", "ratio", "max U", "mean U", "unknown", "exact");
      nlohmann::json all = nlohmann::json::array();
      for (int i = 0; i < routes->routes_size(); ++i) {
        const auto& rr = routes->routes(i).report();
        std::cout << absl::StrFormat(
            "%8.2f %9.1f %9.1f %8.3f %8.2f %8.2f %8.0f%% %6s\n", risk_sweep[i], rr.length_m(),
            rr.cost(), rr.ratio_to_grid_optimum(), rr.max_uncertainty(), rr.mean_uncertainty(),
            100 * rr.unknown_fraction(), rr.exact() ? "yes" : "no");
        auto j = regolith::clients::routeJson(routes->routes(i));
        j["risk_weight"] = risk_sweep[i];
        all.push_back(j);
      }
      writeJson(json_path, all);
      return 0;
    }
    absl::StatusOr<v1::PlanPathResponse> r;
    if (!map_file.empty()) {
      const bool pricing_given = plan->count("--risk-weight") + plan->count("--cvar") +
                                     plan->count("--unknown") + plan->count("--novel") >
                                 0;
      r = planOffline(map_file, req, planner_name, pricing_given);
    } else {
      r = client.plan(req, seconds + 30);
    }
    if (!r.ok()) return report(r.status(), "plan");
    std::cout << regolith::clients::routeSummary(*r) << "\n";
    writeJson(json_path, regolith::clients::routeJson(*r));
    if (!geojson_path.empty()) writeJson(geojson_path, regolith::clients::routeGeoJson(*r));
    return 0;
  }
  return 1;
}
