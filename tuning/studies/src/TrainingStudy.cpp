#include "regolith/tuning/TrainingStudy.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <mutex>
#include <thread>

#include "TrainingObjective.h"
#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/tuning/ClusterStudies.h"

namespace regolith::tuning {
namespace fs = std::filesystem;

Objective trainingObjective(const TrainingStudyJob& job, const classifier::TrainingData& d,
                            const std::string& bundles_dir) {
  const int classes = static_cast<int>(d.dataset.class_names.size());
  const fs::path bundles = bundles_dir;
  return [&job, &d, classes, bundles](const Config& cfg,
                                      const RunContext& ctx) -> absl::StatusOr<RunOutcome> {
    classifier::ModelSpec spec = job.train.model;
    classifier::TrainOptions training = job.train.training;
    configureRun(cfg, ctx, spec, training);
    auto model =
        classifier::TerrainClassifier::create(spec, static_cast<int>(d.channels.size()),
                                              job.train.windows.window_samples, classes, ctx.seed);
    if (!model.ok()) return model.status();
    auto report = model->train(d.parts.train, d.parts.validation, training);
    if (!report.ok()) return report.status();
    double best = INFINITY, val_acc = 0;
    for (const auto& e : report->epochs) {
      if (e.validation_loss < best) best = e.validation_loss, val_acc = e.validation_accuracy;
    }
    auto prediction = model->predict(d.parts.test);
    if (!prediction.ok()) return prediction.status();
    const auto test = classifier::computeMetrics(*prediction, d.parts.test.labels, classes);
    RunOutcome out;
    out.loss = best;
    out.metrics = classifier::metricsJson(test, d.dataset.class_names);
    out.metrics["validation_accuracy"] = val_acc;
    out.metrics["epochs"] = training.epochs;
    out.metrics["train_seconds"] = report->seconds;
    if (ctx.max_budget) {
      classifier::TrainingJob run = job.train;
      run.training = training;
      auto info = classifier::describeBundle(run, d, model->spec(), test, *report);
      classifier::ModelBundle bundle(std::move(info), std::move(*model));
      if (auto s = bundle.save((bundles / ctx.config_id).string()); !s.ok()) return s;
    }
    return out;
  };
}

namespace {

absl::StatusOr<SearchSpace> studySpace(const TrainingStudyJob& job) {
  auto space = SearchSpace::paperSpace(job.train.model.architecture);
  if (!space.ok() || job.space_yaml.empty()) return space;
  return SearchSpace::fromYaml(job.space_yaml, *space, tunableParameters());
}

// Whole lines to a stream shared with other threads, one line at a time, with a prefix (the
// studies of a grid running side by side).
class PrefixedLines : public std::streambuf {
 public:
  PrefixedLines(std::ostream& out, std::mutex& mutex, std::string prefix)
      : out_(out), mutex_(mutex), prefix_(std::move(prefix)) {}
  ~PrefixedLines() override {
    if (!line_.empty()) overflow('\n');
  }

 protected:
  int overflow(int c) override {
    if (c == traits_type::eof()) return 0;
    line_.push_back(static_cast<char>(c));
    if (c == '\n') {
      std::lock_guard lock(mutex_);
      out_ << prefix_ + line_;  // one write: other writers (the MPI status lines) may interleave
      out_.flush();
      line_.clear();
    }
    return c;
  }
  std::streamsize xsputn(const char* s, std::streamsize n) override {
    for (std::streamsize i = 0; i < n; ++i) overflow(static_cast<unsigned char>(s[i]));
    return n;
  }

 private:
  std::ostream& out_;
  std::mutex& mutex_;
  std::string prefix_, line_;
};

nlohmann::json studySummary(const TrainingStudyJob& job, const StudyResult& result) {
  const auto& t = job.train;
  nlohmann::json summary = {{"method", methodName(job.study.method)},
                            {"architecture", t.model.architecture},
                            {"uq_method", t.model.uq_method},
                            {"inputs", t.input_set},
                            {"window", t.windows.window_samples},
                            {"step", t.windows.step_samples},
                            {"subsample", t.windows.stride},
                            {"max_budget", job.study.max_budget},
                            {"runs", result.runs.size()},
                            {"resumed_runs", result.resumed_runs},
                            {"total_epochs", result.total_epochs}};
  auto curve = nlohmann::json::array();
  for (const auto& [epochs, loss] : result.best_loss_vs_epochs) {
    curve.push_back({epochs, std::isfinite(loss) ? nlohmann::json(loss) : nlohmann::json(nullptr)});
  }
  summary["best_loss_vs_epochs"] = curve;
  return summary;
}

// The grid file's window settings; the base's when it has none.
absl::StatusOr<std::vector<telemetry::WindowSpec>> gridSequences(const YAML::Node& g,
                                                                 const TrainingStudyJob& base,
                                                                 const std::string& grid_yaml) {
  std::vector<telemetry::WindowSpec> sequences;
  if (!g["sequences"]) return std::vector<telemetry::WindowSpec>{base.train.windows};
  int row = 0;
  for (const auto& s : g["sequences"]) {
    telemetry::WindowSpec w;
    if (!s["window"] || !s["step"]) {
      return absl::InvalidArgumentError(
          absl::StrCat(grid_yaml, ": sequences[", row, "] needs window and step"));
    }
    w.window_samples = s["window"].as<int>();
    w.step_samples = s["step"].as<int>();
    w.stride = s["subsample"] ? s["subsample"].as<int>() : 1;
    if (w.window_samples < 1 || w.step_samples < 1 || w.stride < 1) {
      return absl::InvalidArgumentError(absl::StrCat(grid_yaml, ": sequences[", row,
                                                     "]: window, step and subsample must be >= 1"));
    }
    sequences.push_back(w);
    ++row;
  }
  return sequences;
}
}  // namespace

std::vector<std::string> tunableParameters() {
  std::vector<std::string> names = {"conv_layers",   "lstm_layers", "layers",
                                    "pool",          "batch_size",  "dropout",
                                    "learning_rate", "head",        "dropout_at"};
  for (int k = 1; k <= 3; ++k) {
    for (const char* base : {"filters_", "kernel_", "lstm_units_"})
      names.push_back(absl::StrCat(base, k));
  }
  return names;
}

void applyConfig(const Config& cfg, classifier::ModelSpec& spec,
                 classifier::TrainOptions& training) {
  const auto layerCount = [&](const char* name, std::size_t current) {
    return static_cast<std::size_t>(
        cfg.number(name, cfg.number("layers", static_cast<double>(current))));
  };
  const auto perLayer = [&](std::vector<int>& values, std::size_t layers, const char* base) {
    values.resize(layers, values.empty() ? 16 : values.back());
    for (std::size_t k = 0; k < layers; ++k) {
      values[k] = static_cast<int>(cfg.number(absl::StrCat(base, k + 1), values[k]));
    }
  };
  if (spec.architecture == "cnn" || spec.architecture == "cnn-lstm") {
    const auto layers = layerCount("conv_layers", spec.filters.size());
    perLayer(spec.filters, layers, "filters_");
    perLayer(spec.kernels, layers, "kernel_");
  }
  if (spec.architecture == "lstm" || spec.architecture == "cnn-lstm") {
    perLayer(spec.lstm_units, layerCount("lstm_layers", spec.lstm_units.size()), "lstm_units_");
  }
  spec.pool = static_cast<int>(cfg.number("pool", spec.pool));
  spec.dropout = static_cast<float>(cfg.number("dropout", spec.dropout));
  spec.head = cfg.category("head", spec.head);
  spec.dropout_at = cfg.category("dropout_at", spec.dropout_at);
  if (const std::string front_end = cfg.category("front_end", ""); !front_end.empty()) {
    spec.member_front_ends.clear();
    if (front_end == kMixedFrontEnds) {
      // Raw members and a last one that reads raw+spectrogram, which needs the gap head.
      spec.front_end = "raw";
      if (spec.uq_method == "ensemble" && spec.ensemble_members >= 2) {
        spec.member_front_ends.assign(static_cast<std::size_t>(spec.ensemble_members), "raw");
        spec.member_front_ends.back() = "raw+spectrogram";
        spec.head = "gap";
      }
    } else {
      spec.front_end = front_end;  // every member's
    }
  }
  if (double scale = 0; absl::SimpleAtod(cfg.category("level_offsets", "given"), &scale)) {
    training.augment_offsets = "measured";
    training.augment_offset_scale = scale;
    training.member_offset_scales.clear();
  }
  training.batch_size = static_cast<int>(cfg.number("batch_size", training.batch_size));
  training.learning_rate = cfg.number("learning_rate", training.learning_rate);
}

void configureRun(const Config& cfg, const RunContext& run, classifier::ModelSpec& spec,
                  classifier::TrainOptions& training) {
  applyConfig(cfg, spec, training);
  training.epochs = std::max(1, static_cast<int>(std::lround(run.budget)));
  training.patience = training.epochs;
  training.seed = run.seed;
  training.threads = 0;
}

absl::StatusOr<nlohmann::json> runTrainingStudy(const TrainingStudyJob& job, std::ostream& progress,
                                                StudyCluster* cluster, int index) {
  auto space = studySpace(job);
  if (!space.ok()) return space.status();
  const auto& t = job.train;
  if (auto s = classifier::validateModelSpec(t.model, 1, t.windows.window_samples, 2); !s.ok())
    return s;
  auto loaded = classifier::loadTrainingData(t);
  if (!loaded.ok()) return loaded.status();
  const auto data = std::make_shared<const classifier::TrainingData>(std::move(*loaded));
  const classifier::TrainingData& d = *data;
  std::unique_ptr<RunExecutor> remote;
  StudyOptions options = job.study;
  if (cluster) {
    remote = cluster->executorFor(index, job, data);
    options.executor = remote.get();
  }
  progress << absl::StrFormat(
      "tune: %s + %s, %d channels, windows train %d / validation %d / test %d; %s, %s\n",
      t.model.architecture, t.model.uq_method, d.channels.size(), d.parts.train.count,
      d.parts.validation.count, d.parts.test.count, methodName(job.study.method),
      cluster ? absl::StrFormat("%d worker ranks", cluster->workers())
              : absl::StrFormat("%d workers", job.study.workers));
  if (d.parts.validation.count == 0)
    return absl::FailedPreconditionError("tune: the split leaves no validation windows");
  classifier::setLibTorchThreads(1);  // each evaluation single-threaded; workers run in parallel
  const auto bundles = (fs::path(job.study.out_dir) / "bundles").string();
  auto result = runStudy(*space, options, trainingObjective(job, d, bundles), progress);
  if (!result.ok()) return result.status();

  auto summary = studySummary(job, *result);
  if (result->incumbent >= 0) {
    const auto& r = result->runs[static_cast<std::size_t>(result->incumbent)];
    summary["incumbent"] = runJson(r);
    const auto incumbent = fs::path(job.study.out_dir) / "incumbent";
    std::error_code ec;
    fs::remove_all(incumbent, ec);
    fs::copy(fs::path(job.study.out_dir) / "bundles" / r.config_id, incumbent,
             fs::copy_options::recursive, ec);
    if (ec) return absl::DataLossError(absl::StrCat(incumbent.string(), ": ", ec.message()));
    progress << absl::StrFormat("incumbent %s (validation loss %.4f, test accuracy %.3f) -> %s\n",
                                r.config_id, r.loss, r.metrics.value("accuracy", 0.0),
                                incumbent.string());
  }
  std::ofstream(fs::path(job.study.out_dir) / "summary.json") << summary.dump(2) << "\n";
  return summary;
}

absl::StatusOr<std::vector<TrainingStudyJob>> gridStudies(const TrainingStudyJob& base,
                                                          const std::string& grid_yaml) {
  std::vector<TrainingStudyJob> studies;
  try {
    const YAML::Node g = YAML::LoadFile(grid_yaml);
    const auto list = [&](const char* key, std::vector<std::string> fallback) {
      return g[key] ? g[key].as<std::vector<std::string>>() : fallback;
    };
    const auto inputs = list("inputs", {base.train.input_set});
    const auto uqs = list("uq", {base.train.model.uq_method});
    const auto archs = list("architectures", {base.train.model.architecture});
    auto sequences = gridSequences(g, base, grid_yaml);
    if (!sequences.ok()) return sequences.status();
    for (const auto& in : inputs) {
      for (const auto& uq : uqs) {
        for (const auto& arch : archs) {
          for (const auto& w : *sequences) {
            TrainingStudyJob t = base;
            t.train.input_set = in;
            t.train.model.uq_method = uq;
            t.train.model.architecture = arch;
            t.train.windows = w;
            const auto name =
                absl::StrCat(in, "-", uq, "-", arch, "-w", w.window_samples, "-s", w.step_samples,
                             w.stride > 1 ? absl::StrCat("-f", w.stride) : "");
            t.study.out_dir = (fs::path(base.study.out_dir) / name).string();
            if (auto st = classifier::validateModelSpec(t.train.model, 1, w.window_samples, 2);
                !st.ok()) {
              return absl::InvalidArgumentError(
                  absl::StrCat(grid_yaml, ": study ", name, ": ", st.message()));
            }
            if (auto sp = SearchSpace::paperSpace(arch); !sp.ok()) {
              return absl::InvalidArgumentError(
                  absl::StrCat(grid_yaml, ": study ", name, ": ", sp.status().message()));
            }
            studies.push_back(std::move(t));
          }
        }
      }
    }
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(grid_yaml, ": ", e.what()));
  }
  return studies;
}

absl::StatusOr<std::vector<std::string>> runStudyGrid(const std::vector<TrainingStudyJob>& studies,
                                                      std::ostream& progress,
                                                      StudyCluster* cluster) {
  const int parallel =
      cluster ? std::clamp(cluster->workers(), 1, static_cast<int>(studies.size())) : 1;
  std::mutex mutex;  // the shared progress stream, `failure` and `done`
  std::atomic<std::size_t> next{0};
  absl::Status failure;
  std::vector<char> done(studies.size(), 0);
  const auto work = [&] {
    for (std::size_t i; (i = next.fetch_add(1)) < studies.size();) {
      {
        std::lock_guard lock(mutex);
        if (!failure.ok()) return;
      }
      const auto name = fs::path(studies[i].study.out_dir).filename().string();
      PrefixedLines lines(progress, mutex, parallel > 1 ? absl::StrCat("[", name, "] ") : "");
      std::ostream out(&lines);
      out << absl::StrFormat("=== study %d/%d: %s\n", i + 1, studies.size(), name);
      auto summary = runTrainingStudy(studies[i], out, cluster, static_cast<int>(i));
      out.flush();
      std::lock_guard lock(mutex);
      if (!summary.ok() && failure.ok()) {
        failure = absl::Status(
            summary.status().code(),
            absl::StrCat("study ", studies[i].study.out_dir, ": ", summary.status().message()));
      }
      done[i] = summary.ok();
    }
  };
  std::vector<std::thread> threads;
  for (int t = 1; t < parallel; ++t) threads.emplace_back(work);
  work();
  for (auto& t : threads) t.join();
  if (!failure.ok()) return failure;
  std::vector<std::string> finished;
  for (std::size_t i = 0; i < studies.size(); ++i) {
    if (done[i]) finished.push_back(fs::path(studies[i].study.out_dir).filename().string());
  }
  return finished;
}

}  // namespace regolith::tuning
