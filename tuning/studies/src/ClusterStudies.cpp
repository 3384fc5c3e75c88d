#include "regolith/tuning/ClusterStudies.h"

#include <unistd.h>

#include <atomic>
#include <cstring>
#include <filesystem>
#include <fstream>
#include <map>
#include <mutex>
#include <sstream>

#include "TrainingObjective.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/classifier/TerrainClassifier.h"
#include "regolith/cluster/Worker.h"

namespace regolith::tuning {
namespace fs = std::filesystem;
using cluster::Message;

namespace {

template <typename T>
std::string bytesOf(const T* data, std::size_t count) {
  return std::string(reinterpret_cast<const char*>(data), count * sizeof(T));
}

template <typename Vec>
absl::Status copyBytes(const std::string& blob, Vec& out, std::size_t count, const char* what) {
  using T = typename Vec::value_type;
  if (blob.size() != count * sizeof(T)) {
    return absl::DataLossError(absl::StrFormat("prepared windows: %s holds %d bytes, not %d", what,
                                               blob.size(), count * sizeof(T)));
  }
  out.resize(count);
  if (count > 0) std::memcpy(out.data(), blob.data(), blob.size());
  return absl::OkStatus();
}

constexpr const char* kPartNames[] = {"train", "validation", "test"};

template <typename Parts>
auto* partOf(Parts& p, int k) {
  return k == 0 ? &p.train : k == 1 ? &p.validation : &p.test;
}

// A bundle folder's files as blobs (flat: a bundle has no subfolders), and back.
absl::Status packFolder(const fs::path& dir, Message& out) {
  auto names = nlohmann::json::array();
  std::error_code ec;
  for (const auto& entry : fs::directory_iterator(dir, ec)) {
    if (!entry.is_regular_file()) continue;
    std::ifstream in(entry.path(), std::ios::binary);
    std::ostringstream bytes;
    bytes << in.rdbuf();
    names.push_back(entry.path().filename().string());
    out.blobs.push_back(bytes.str());
  }
  if (ec) return absl::DataLossError(absl::StrCat(dir.string(), ": ", ec.message()));
  out.header["bundle_files"] = names;
  return absl::OkStatus();
}

absl::Status unpackFolder(const Message& m, std::size_t first_blob, const fs::path& dir) {
  const auto& names = m.header.at("bundle_files");
  std::error_code ec;
  fs::remove_all(dir, ec);
  fs::create_directories(dir, ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(dir.string(), ": ", ec.message()));
  for (std::size_t i = 0; i < names.size(); ++i) {
    const auto name = names[i].get<std::string>();
    if (name.find('/') != std::string::npos || name == "..") {
      return absl::DataLossError(absl::StrCat("bundle file name '", name, "' is not a plain name"));
    }
    std::ofstream out(dir / name, std::ios::binary);
    const auto& blob = m.blobs.at(first_blob + i);
    out.write(blob.data(), static_cast<std::streamsize>(blob.size()));
    if (!out) return absl::DataLossError(absl::StrCat((dir / name).string(), ": write failed"));
  }
  return absl::OkStatus();
}

// A scratch folder on a worker, removed when it goes out of scope.
struct ScratchDir {
  fs::path path;
  explicit ScratchDir(int rank) {
    static std::atomic<int> count{0};
    path = fs::temp_directory_path() /
           absl::StrFormat("regolith-rank%d-%d-%d", rank, ::getpid(), count.fetch_add(1));
    fs::create_directories(path);
  }
  ~ScratchDir() {
    std::error_code ec;
    fs::remove_all(path, ec);
  }
};

}  // namespace

Message trainingDataMessage(const classifier::TrainingData& d) {
  Message m;
  const auto& idle = d.spec.idle;
  m.header = {{"class_names", d.dataset.class_names},
              {"channels", d.channels},
              {"rate_hz", d.spec.rate_hz},
              {"idle",
               {{"speed_channels", idle.speed_channels},
                {"threshold", idle.threshold},
                {"min_seconds", idle.min_seconds}}},
              {"mean", d.parts.normalizer.mean()},
              {"stddev", d.parts.normalizer.stddev()},
              {"dropped_mixed", d.parts.dropped_mixed},
              {"recordings", d.dataset.recordings.size()}};
  auto parts = nlohmann::json::array();
  for (int k = 0; k < 3; ++k) {
    const auto* b = partOf(d.parts, k);
    parts.push_back({{"name", kPartNames[k]},
                     {"count", b->count},
                     {"channels", b->channels},
                     {"window", b->window}});
    m.blobs.push_back(bytesOf(b->data.data(), b->data.size()));
    m.blobs.push_back(bytesOf(b->labels.data(), b->labels.size()));
  }
  m.header["parts"] = parts;
  return m;
}

absl::StatusOr<classifier::TrainingData> trainingDataFromMessage(const Message& m) {
  classifier::TrainingData d;
  try {
    const auto& h = m.header;
    d.dataset.class_names = h.at("class_names").get<std::vector<std::string>>();
    d.spec.classes = d.dataset.class_names;
    d.channels = h.at("channels").get<std::vector<std::string>>();
    d.spec.rate_hz = h.at("rate_hz").get<double>();
    d.spec.idle.speed_channels = h.at("idle").at("speed_channels").get<std::vector<std::string>>();
    d.spec.idle.threshold = h.at("idle").at("threshold").get<double>();
    d.spec.idle.min_seconds = h.at("idle").at("min_seconds").get<double>();
    d.parts.normalizer = classifier::Normalizer(h.at("mean").get<std::vector<float>>(),
                                                h.at("stddev").get<std::vector<float>>());
    d.parts.dropped_mixed = h.at("dropped_mixed").get<std::size_t>();
    const auto& parts = h.at("parts");
    if (parts.size() != 3 || m.blobs.size() != 6) {
      return absl::DataLossError("prepared windows: need 3 parts and 6 blobs");
    }
    for (int k = 0; k < 3; ++k) {
      auto* b = partOf(d.parts, k);
      b->count = parts[k].at("count").get<int>();
      b->channels = parts[k].at("channels").get<int>();
      b->window = parts[k].at("window").get<int>();
      const auto n = static_cast<std::size_t>(b->count);
      if (auto s = copyBytes(m.blobs[2 * k], b->data, n * b->channels * b->window, kPartNames[k]);
          !s.ok())
        return s;
      if (auto s = copyBytes(m.blobs[2 * k + 1], b->labels, n, kPartNames[k]); !s.ok()) return s;
    }
  } catch (const std::exception& e) {
    return absl::DataLossError(absl::StrCat("prepared windows: ", e.what()));
  }
  return d;
}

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
    return cluster_.pool().run(
        std::move(tasks),
        [&](std::size_t i, cluster::TaskResult r) { finished(i, toResult(requests[i], r)); },
        may_start);
  }

  int slots() const override { return cluster_.pool().workers(); }

 private:
  RunResult toResult(const RunRequest& q, cluster::TaskResult& r) const {
    RunResult out;
    if (!r.message.ok()) {
      out.failed = true, out.loss = INFINITY, out.error = std::string(r.message.status().message());
    } else if (auto parsed = runResultFromJson(r.message->header); !parsed.ok()) {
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
  std::vector<classifier::ClassificationMetrics> per_fold(tasks.size());
  std::vector<std::string> class_names;
  absl::Status failure;
  auto s = impl_->pool().run(std::move(tasks), [&](std::size_t k, cluster::TaskResult r) {
    absl::Status st = r.message.status();
    if (st.ok()) {
      const auto& h = r.message->header;
      class_names = h.at("class_names").get<std::vector<std::string>>();
      auto m = classifier::metricsFromJson(h.at("metrics"), class_names);
      st = m.status();
      if (m.ok()) per_fold[k] = std::move(*m);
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
    classifier::printMetrics(progress, per_fold[k], class_names);
    progress.flush();
  });
  if (!s.ok()) return s;
  if (!failure.ok()) return failure;
  return classifier::summariseFolds(job, std::move(per_fold), std::move(class_names), progress);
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
  // The data a task trains on: sent with it, or read here (kept for the next task).
  absl::StatusOr<std::shared_ptr<const classifier::TrainingData>> dataFor(
      const std::string& key, const Message* sent, const classifier::TrainingJob& job) {
    if (auto it = kept_.find(key); it != kept_.end()) return it->second;
    absl::StatusOr<classifier::TrainingData> d =
        sent ? trainingDataFromMessage(*sent) : classifier::loadTrainingData(job);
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
                 {"class_names", r->class_names}},
                {}};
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
  return cluster::serveTasks(
      job, [&](const Message& task, const Message* data) { return state.handle(task, data); });
}

}  // namespace regolith::tuning
