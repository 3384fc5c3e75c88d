#include "ClusterRuns.h"

#include <functional>
#include <iostream>

#include "CliOutput.h"
#include "absl/strings/str_cat.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/clients/Duration.h"

namespace regolith::clients {

void addClusterFlags(CLI::App* app, ClusterFlags& f) {
  const std::string group = "MPI (under mpirun / srun)";
  app->add_option("--mpi-data", f.data,
                  "read: every rank reads the dataset from its own path (a shared file "
                  "system); send: rank 0 sends the prepared windows")
      ->check(CLI::IsMember({"read", "send"}))
      ->group(group)
      ->capture_default_str();
  app->add_option("--mpi-bundles", f.bundles,
                  "shared: workers write bundles into the (shared) output folder; send: they "
                  "send them back to rank 0")
      ->check(CLI::IsMember({"shared", "send"}))
      ->group(group)
      ->capture_default_str();
  app->add_option("--heartbeat-timeout", f.heartbeat_timeout,
                  "a worker silent this long is lost and its run requeued")
      ->group(group)
      ->capture_default_str();
  app->add_option("--run-timeout", f.run_timeout,
                  "a run longer than this is requeued and its worker told to exit (0: none)")
      ->group(group)
      ->capture_default_str();
  app->add_option("--status-every", f.status_every, "one line per rank this often (0: never)")
      ->group(group)
      ->capture_default_str();
}

absl::StatusOr<tuning::ClusterOptions> clusterOptions(const ClusterFlags& f) {
  tuning::ClusterOptions o;
  o.send_data = f.data == "send";
  o.send_bundles = f.bundles == "send";
  for (const auto& [flag, text, target] :
       {std::tuple<const char*, const std::string*, double*>{
            "--heartbeat-timeout", &f.heartbeat_timeout, &o.pool.heartbeat_timeout_s},
        {"--run-timeout", &f.run_timeout, &o.pool.task_timeout_s},
        {"--status-every", &f.status_every, &o.pool.status_every_s}}) {
    if (*text == "0") {  // off (the heartbeat timeout is checked below)
      *target = 0;
      continue;
    }
    auto seconds = parseDuration(*text, flag);
    if (!seconds.ok()) return seconds.status();
    *target = *seconds;
  }
  if (o.pool.heartbeat_timeout_s < 5) {
    return absl::InvalidArgumentError(
        "--heartbeat-timeout must be at least 5 s (workers beat every 2 s)");
  }
  return o;
}

namespace {

// The worker ranks serve `jobs`; rank 0 leads with the cluster and keeps what `lead` returns
// for --json. The exit code.
int onCluster(cluster::MpiJob& job, const ClusterFlags& flags, const std::string& command,
              const tuning::WorkerJobs& jobs,
              const std::function<absl::StatusOr<nlohmann::json>(tuning::StudyCluster&)>& lead,
              nlohmann::json& summary) {
  auto options = clusterOptions(flags);
  if (!options.ok()) return report(options.status(), command);
  if (job.rank() > 0) {
    auto s = tuning::serveStudies(job, jobs, *options);
    return s.ok() ? 0 : report(s, absl::StrCat(command, " (rank ", job.rank(), ")"));
  }
  tuning::StudyCluster cluster(job, *options, std::cout);
  std::cout << command << ": rank 0 of " << job.size() << " schedules; " << job.size() - 1
            << " worker ranks evaluate\n";
  auto r = lead(cluster);
  if (!r.ok()) return report(r.status(), command);
  summary = std::move(*r);
  return 0;
}

}  // namespace

int runStudiesOnCluster(cluster::MpiJob& job, const ClusterFlags& flags,
                        const std::vector<tuning::TrainingStudyJob>& studies, bool grid,
                        nlohmann::json& summary) {
  tuning::WorkerJobs jobs;
  jobs.studies = studies;
  return onCluster(
      job, flags, "tune", jobs,
      [&](tuning::StudyCluster& cluster) -> absl::StatusOr<nlohmann::json> {
        if (!grid) return tuning::runTrainingStudy(studies.front(), std::cout, &cluster, 0);
        auto finished = tuning::runStudyGrid(studies, std::cout, &cluster);
        if (!finished.ok()) return finished.status();
        return nlohmann::json(*finished);
      },
      summary);
}

int crossValidateOnCluster(cluster::MpiJob& job, const ClusterFlags& flags,
                           const classifier::TrainingJob& train, nlohmann::json& summary) {
  tuning::WorkerJobs jobs;
  jobs.cross_validation = train;
  return onCluster(
      job, flags, "train", jobs,
      [&](tuning::StudyCluster& cluster) -> absl::StatusOr<nlohmann::json> {
        auto cv = cluster.crossValidate(train, std::cout);
        if (!cv.ok()) return cv.status();
        return classifier::crossValidationJson(*cv);
      },
      summary);
}

}  // namespace regolith::clients
