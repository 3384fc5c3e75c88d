#include "regolith/tuning/ClusterStudies.h"

#include <filesystem>
#include <map>
#include <mutex>
#include <sstream>

#include "ClusterWire.h"
#include "TrainingObjective.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/classifier/TerrainClassifier.h"
#include "regolith/cluster/Worker.h"

namespace regolith::tuning {
using cluster::Message;

// ---------------------------------------------------------------------------------------------
// Rank 0.

class StudyCluster::Impl {
 public:
  Impl(cluster::MpiJob& job, ClusterOptions o, std::ostream& progress)
      : o_(o),
        pool_(
            job, o.pool, [this](const std::string& key) { return provide(key); }, progress) {}

  // Data a worker may ask for, by key: made when first asked.
  void offer(const std::string& key, std::function<absl::StatusOr<Message>()> make) {
    std::lock_guard lock(mutex_);
    offers_[key] = std::move(make);
  }

  cluster::WorkPool& pool() { return pool_; }
  const ClusterOptions& options() const { return o_; }

 private:
  absl::StatusOr<Message> provide(const std::string& key) {
    std::function<absl::StatusOr<Message>()> make;
    {
      std::lock_guard lock(mutex_);
      const auto it = offers_.find(key);
      if (it == offers_.end()) return absl::NotFoundError(absl::StrCat("no data named ", key));
      make = it->second;
    }
    return make();
  }

  const ClusterOptions o_;
  std::mutex mutex_;
  std::map<std::string, std::function<absl::StatusOr<Message>()>> offers_;
  cluster::WorkPool pool_;  // last: its dispatcher calls provide()
};

namespace {

// A study's runs as pool tasks: {"kind": "run", "study": index, "request": ...}.
class PoolExecutor final : public RunExecutor {
 public:
  PoolExecutor(StudyCluster::Impl& cluster, int index, const TrainingStudyJob& study)
      : cluster_(cluster), index_(index), study_(study) {}

  absl::Status evaluate(const std::vector<RunRequest>& requests, const Finished& finished,
                        const MayStart& may_start) override {
    std::vector<cluster::Task> tasks;
    for (const auto& q : requests) {
      cluster::Task t;
      t.message.header = {{"kind", "run"}, {"study", index_}, {"request", runRequestJson(q)}};
      if (cluster_.options().send_data) t.data_key = absl::StrCat("study-", index_);
      t.label = absl::StrFormat("%s run %s budget %.3g",
                                fs::path(study_.study.out_dir).filename().string(),
                                q.context.config_id, q.context.budget);
      tasks.push_back(std::move(t));
    }
    // A run that fails is a result; a worker that cannot run it at all (its data will not load,
    // say) fails the study, as it would in one process.
    absl::Status broken;
    auto s = cluster_.pool().run(
        std::move(tasks),
        [&](std::size_t i, cluster::TaskResult r) {
          if (!r.message.ok()) {
            if (broken.ok()) broken = r.message.status();
            return;
          }
          finished(i, toResult(requests[i], r));
        },
        may_start);
    return s.ok() ? broken : s;
  }

 private:
  RunResult toResult(const RunRequest& q, cluster::TaskResult& r) const {
    RunResult out;
    if (auto parsed = runResultFromJson(r.message->header); !parsed.ok()) {
      out.failed = true, out.loss = INFINITY, out.error = std::string(parsed.status().message());
    } else {
      out = std::move(*parsed);
      if (r.message->header.contains("bundle_files")) {
        const auto dir = fs::path(study_.study.out_dir) / "bundles" / q.context.config_id;
        if (auto s = unpackFolder(*r.message, 0, dir); !s.ok()) {
          out.failed = true, out.loss = INFINITY, out.error = std::string(s.message());
        }
      }
    }
    out.lost_attempts = r.lost_attempts;
    return out;
  }

  StudyCluster::Impl& cluster_;
  int index_;
  const TrainingStudyJob& study_;
};

}  // namespace

StudyCluster::StudyCluster(cluster::MpiJob& job, ClusterOptions options, std::ostream& progress)
    : impl_(std::make_unique<Impl>(job, options, progress)) {}

StudyCluster::~StudyCluster() = default;

int StudyCluster::workers() const { return impl_->pool().workers(); }

std::unique_ptr<RunExecutor> StudyCluster::executorFor(
    int index, const TrainingStudyJob& study,
    std::shared_ptr<const classifier::TrainingData> data) {
  impl_->offer(absl::StrCat("study-", index),
               [data]() -> absl::StatusOr<Message> { return trainingDataMessage(*data); });
  return std::make_unique<PoolExecutor>(*impl_, index, study);
}

absl::StatusOr<classifier::CrossValidation> StudyCluster::crossValidate(
    const classifier::TrainingJob& job, std::ostream& progress) {
  if (job.split.folds < 2) return absl::InvalidArgumentError("cross-validation needs --folds >= 2");
  std::vector<cluster::Task> tasks;
  for (int k = 0; k < job.split.folds; ++k) {
    cluster::Task t;
    t.message.header = {{"kind", "fold"}, {"fold", k}};
    if (impl_->options().send_data) {
      t.data_key = absl::StrCat("fold-", k);
      impl_->offer(t.data_key, [job, k]() -> absl::StatusOr<Message> {
        classifier::TrainingJob fold = job;
        fold.split.fold = k;
        auto d = classifier::loadTrainingData(fold);
        if (!d.ok()) return d.status();
        return trainingDataMessage(*d);
      });
    }
    t.label = absl::StrFormat("fold %d/%d", k + 1, job.split.folds);
    tasks.push_back(std::move(t));
  }
  progress << absl::StrFormat("cross-validation: %d folds on %d worker ranks\n", job.split.folds,
                              workers());
  std::vector<classifier::FoldResult> per_fold(tasks.size());
  absl::Status failure;
  auto s = impl_->pool().run(std::move(tasks), [&](std::size_t k, cluster::TaskResult r) {
    absl::Status st = r.message.status();
    auto& fold = per_fold[k];
    if (st.ok()) {
      const auto& h = r.message->header;
      fold.class_names = h.at("class_names").get<std::vector<std::string>>();
      auto m = classifier::metricsFromJson(h.at("metrics"), fold.class_names);
      st = m.status();
      if (m.ok()) fold.test = std::move(*m);
      if (st.ok()) {
        auto o = h.contains("outcomes")
                     ? classifier::outcomesFromJson(h.at("outcomes"))
                     : absl::InvalidArgumentError("the worker's fold result has no outcomes");
        st = o.status();
        if (o.ok()) fold.outcomes = std::move(*o);
      }
      if (st.ok() && h.contains("unseen_terrain")) {
        auto u = classifier::unseenFromJson(h.at("unseen_terrain"));
        st = u.status();
        if (u.ok()) fold.unseen = std::move(*u);
      }
      if (st.ok() && h.contains("known_flagged_share")) {
        const auto& share = h.at("known_flagged_share");
        if (share.is_number()) {
          fold.known_flagged_share = share.get<double>();
        } else {
          st = absl::InvalidArgumentError(
              "the worker's fold result has a known_flagged_share that is not a number");
        }
      }
      if (st.ok() && h.contains("bundle_files")) {
        st = unpackFolder(*r.message, 0, fs::path(job.out_dir) / absl::StrCat("fold-", k));
      }
    }
    if (!st.ok()) {
      if (failure.ok())
        failure = absl::Status(st.code(), absl::StrCat("fold ", k, ": ", st.message()));
      return;
    }
    progress << absl::StrFormat("fold %d/%d done on rank %d\n", k + 1, per_fold.size(), r.rank);
    classifier::printMetrics(progress, fold.test, fold.class_names);
    if (fold.known_flagged_share)
      classifier::printKnownFlagged(progress, *fold.known_flagged_share);
    if (fold.unseen) classifier::printUnseen(progress, *fold.unseen);
    progress.flush();
  });
  if (!s.ok()) return s;
  if (!failure.ok()) return failure;
  return classifier::summariseFolds(job, std::move(per_fold), progress);
}

// ---------------------------------------------------------------------------------------------
// Worker ranks.

namespace {

// What one worker rank keeps between tasks: the studies' data, loaded or received once.
class WorkerState {
 public:
  WorkerState(cluster::MpiJob& job, const WorkerJobs& jobs, const ClusterOptions& o)
      : rank_(job.rank()), jobs_(jobs), o_(o) {
    classifier::setLibTorchThreads(1);  // as in one process: one thread per evaluation
  }

  absl::StatusOr<Message> handle(const Message& task, const Message* data) {
    const std::string kind = task.header.value("kind", "");
    if (kind == "run") return run(task, data);
    if (kind == "fold") return fold(task, data);
    return absl::InvalidArgumentError(absl::StrCat("unknown task kind '", kind, "'"));
  }

 private:
  // The data a task trains on: decoded from what rank 0 sent (serveTasks keeps that message;
  // one decoded copy at a time), or read here and kept for the next task.
  absl::StatusOr<std::shared_ptr<const classifier::TrainingData>> dataFor(
      const std::string& key, const Message* sent, const classifier::TrainingJob& job) {
    if (sent) {
      auto d = trainingDataFromMessage(*sent);
      if (!d.ok()) return d.status();
      return std::make_shared<const classifier::TrainingData>(std::move(*d));
    }
    if (auto it = kept_.find(key); it != kept_.end()) return it->second;
    auto d = classifier::loadTrainingData(job);
    if (!d.ok()) return d.status();
    if (kept_.size() >= 4) kept_.erase(kept_.begin());
    auto shared = std::make_shared<const classifier::TrainingData>(std::move(*d));
    kept_[key] = shared;
    return shared;
  }

  absl::StatusOr<Message> run(const Message& task, const Message* sent) {
    const int index = task.header.at("study").get<int>();
    if (index < 0 || index >= static_cast<int>(jobs_.studies.size())) {
      return absl::InvalidArgumentError(absl::StrCat("study ", index, " is not in this job"));
    }
    const TrainingStudyJob& study = jobs_.studies[static_cast<std::size_t>(index)];
    auto request = runRequestFromJson(task.header.at("request"));
    if (!request.ok()) return request.status();
    auto d = dataFor(absl::StrCat("study-", index), sent, study.train);
    if (!d.ok()) return d.status();
    std::optional<ScratchDir> scratch;
    if (o_.send_bundles) scratch.emplace(rank_);
    const auto bundles =
        scratch ? scratch->path.string() : (fs::path(study.study.out_dir) / "bundles").string();
    const RunResult result = evaluateRun(trainingObjective(study, **d, bundles), *request);
    Message out{runResultJson(result), {}};
    const auto bundle = fs::path(bundles) / request->context.config_id;
    if (scratch && !result.failed && fs::exists(bundle)) {
      if (auto s = packFolder(bundle, out); !s.ok()) return s;
    }
    return out;
  }

  absl::StatusOr<Message> fold(const Message& task, const Message* sent) {
    if (!jobs_.cross_validation) return absl::InvalidArgumentError("no cross-validation here");
    const int k = task.header.at("fold").get<int>();
    classifier::TrainingJob fold = *jobs_.cross_validation;
    fold.split.fold = k;
    std::optional<ScratchDir> scratch;
    if (o_.send_bundles) scratch.emplace(rank_);
    fold.out_dir = scratch ? scratch->path.string()
                           : (fs::path(fold.out_dir) / absl::StrCat("fold-", k)).string();
    std::ostringstream quiet;  // the epoch lines stay here; rank 0 reports the fold
    absl::StatusOr<classifier::TrainResult> r = absl::UnknownError("fold not trained");
    if (sent) {
      auto d = trainingDataFromMessage(*sent);
      if (!d.ok()) return d.status();
      r = classifier::trainBundle(fold, *d, quiet);
    } else {
      r = classifier::trainBundle(fold, quiet);
    }
    if (!r.ok()) return r.status();
    Message out{{{"metrics", classifier::metricsJson(r->test, r->class_names)},
                 {"outcomes", classifier::outcomesJson(r->outcomes)},
                 {"class_names", r->class_names}},
                {}};
    if (r->unseen) out.header["unseen_terrain"] = classifier::unseenJson(*r->unseen);
    if (r->known_flagged_share) out.header["known_flagged_share"] = *r->known_flagged_share;
    if (scratch) {
      if (auto s = packFolder(scratch->path, out); !s.ok()) return s;
    }
    return out;
  }

  const int rank_;
  const WorkerJobs& jobs_;
  const ClusterOptions& o_;
  std::map<std::string, std::shared_ptr<const classifier::TrainingData>> kept_;
};

}  // namespace

absl::Status serveStudies(cluster::MpiJob& job, const WorkerJobs& jobs,
                          const ClusterOptions& options) {
  WorkerState state(job, jobs, options);
  cluster::WorkerOptions worker;
  worker.rank0_timeout_s = options.pool.heartbeat_timeout_s;
  return cluster::serveTasks(
      job, [&](const Message& task, const Message* data) { return state.handle(task, data); },
      worker);
}

}  // namespace regolith::tuning
