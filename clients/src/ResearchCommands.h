#pragma once
// The research commands, which run here with no server: simulate, train (--cross-validate),
// fit, tune, tune-report, eval, data summary and demo. Registered on the CLI app before
// parsing; run() runs the one that was given.

#include <CLI/CLI.hpp>
#include <string>

#include "ClusterRuns.h"
#include "ResearchFlags.h"
#include "ViewCommand.h"
#include "regolith/classifier/Training.h"
#include "regolith/clients/Demo.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/tuning/Fit.h"
#include "regolith/tuning/TrainingStudy.h"

namespace regolith::clients {

class ResearchCommands {
 public:
  // `json_path` is shared with the other commands' --json.
  ResearchCommands(CLI::App& app, std::string& json_path);
  // The exit code of the command that ran, or -1 when none of these did.
  int run();
  // This process is a rank of an MPI job (not owned; null: a lone process).
  void setMpiJob(cluster::MpiJob* job) { mpi_ = job; }
  // Whether the command given can run over MPI (tune, train --cross-validate).
  bool usesMpi() const;

 private:
  void addSimulate(CLI::App& app);
  void addTrain(CLI::App& app);
  void addFit(CLI::App& app);
  void addTune(CLI::App& app);
  void addEval(CLI::App& app);
  void addData(CLI::App& app);
  // --split-by, the seconds-based windows and the provenance, once parsed; 0 or an exit code.
  int resolveFlags();
  int runData();      // simulate, demo, data summary
  int runStudies();   // tune, fit, tune-report
  int runTraining();  // train, eval
  int runEval();
  // eval's split: the bundle's own (provenance) for every split flag not given, so the test
  // part is the one its model never trained on.
  absl::StatusOr<classifier::SplitOptions> evalSplit(const std::string& model_dir) const;
  // eval on a cross-validation's folder (FoldsEval.cpp): every fold's bundle on its own fold.
  int runFoldsEval(const classifier::EvalOptions& options);

  std::string& json_path_;
  cluster::MpiJob* mpi_ = nullptr;
  ClusterFlags cluster_flags_;
  // Flag targets and subcommands, named after their flags.
  SimulateOptions sim_;
  CLI::App* simulate_ = nullptr;
  classifier::TrainingJob tc_;
  CLI::App* train_ = nullptr;
  bool no_temperature_ = false;
  bool last_epoch_ = false;
  bool no_class_weights_ = false;
  std::string split_by_ = "blocks";
  WindowSeconds train_seconds_;
  SpectrogramSeconds train_spectrogram_;
  bool cross_validate_ = false;
  tuning::FitJob fit_cmd_;
  std::string fit_budget_ = "20m";
  CLI::App* fit_ = nullptr;
  WindowSeconds fit_seconds_;
  tuning::TrainingStudyJob tune_cmd_;
  std::string tune_method_ = "bohb";
  bool print_schedule_ = false;
  CLI::App* tune_ = nullptr;
  WindowSeconds tune_seconds_;
  std::string grid_yaml_;
  CLI::App* tune_report_ = nullptr;
  std::string studies_dir_;
  std::string model_dir_;
  std::string data_path_;
  std::string data_root_;
  classifier::SplitOptions eval_split_;
  CLI::App* eval_ = nullptr;
  std::string predictions_path_;
  bool prediction_vectors_ = false;
  bool unseen_from_untrained_logs_ = false;
  std::string eval_part_ = "test";
  std::string eval_precision_;
  double eval_false_alarm_ = 0;  // 0: each bundle's own
  std::string report_path_;
  telemetry::WindowSpec summary_windows_;
  classifier::SplitOptions summary_split_;
  CLI::App* data_cmd_ = nullptr;
  CLI::App* data_summary_ = nullptr;
  WindowSeconds summary_seconds_;
  DemoOptions demo_options_;
  bool demo_view_ = false;
  ViewFlags view_flags_;
  CLI::App* demo_ = nullptr;
};

// A folder written by `train --cross-validate --out DIR`: cv.json and fold-K bundles, no bundle
// of its own.
bool isCrossValidationFolder(const std::string& dir);

}  // namespace regolith::clients
