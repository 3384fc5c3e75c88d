#include "regolith/clients/OfflineTools.h"

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <fstream>
#include <iomanip>
#include <optional>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/DatasetLoader.h"
#include "regolith/telemetry/LabelledCsv.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/clients/StudyReport.h"
#include "TrainingData.h"
#include "regolith/tuning/Hyperband.h"

namespace regolith::clients {
namespace fs = std::filesystem;

absl::StatusOr<SimulateResult> simulate(const SimulateOptions& o, std::ostream& progress) {
  auto site = sim::Site::generate(o.site);
  if (!site.ok()) return site.status();
  const fs::path out(o.out_dir);
  std::error_code ec;
  fs::create_directories(out / "logs", ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(o.out_dir, ": ", ec.message()));
  SimulateResult result;
  result.class_names = site->classNames();
  result.ground_truth = (out / "site.tif").string();
  if (auto s = site->writeGroundTruth(result.ground_truth); !s.ok()) return s;
  nlohmann::json features = nlohmann::json::array();
  for (int t = 0; t < o.traverses; ++t) {
    const auto waypoints = sim::randomWaypoints(*site, o.waypoints_per_traverse, 8.0,
                                                o.site.seed * 1000 + o.rover.seed * 100 + t);
    sim::RoverOptions rover = o.rover;
    rover.seed = o.rover.seed * 7919 + t;
    auto rec = sim::simulateTraverse(*site, waypoints, rover);
    const auto path = (out / "logs" / absl::StrFormat("%s_%02d.csv", o.prefix, t)).string();
    if (auto s = telemetry::writeLabelledCsv(path, rec, site->classNames()); !s.ok()) return s;
    result.samples += static_cast<std::size_t>(rec.sampleCount());
    // The driven track at 1 Hz, in the body's geographic coordinates (longitude, latitude).
    nlohmann::json line = nlohmann::json::array();
    const auto xi = *rec.columnIndex("x_m"), yi = *rec.columnIndex("y_m");
    const auto every = static_cast<Eigen::Index>(rover.rate_hz);
    for (Eigen::Index i = 0; i < rec.sampleCount(); i += every) {
      if (auto g = site->frame().toGeographic({rec.values(xi, i), rec.values(yi, i)}); g.ok()) {
        line.push_back({g->longitude_deg, g->latitude_deg});
      }
    }
    features.push_back({{"type", "Feature"},
                        {"geometry", {{"type", "LineString"}, {"coordinates", line}}},
                        {"properties",
                         {{"log", fs::path(path).filename().string()},
                          {"seconds", static_cast<double>(rec.sampleCount()) / rover.rate_hz}}}});
    result.logs.push_back(path);
    progress << absl::StrFormat("  simulate [%d/%d] %s: %.0f s\n", t + 1, o.traverses, path,
                                rec.sampleCount() / rover.rate_hz);
  }
  result.tracks = (out / "tracks.geojson").string();
  std::ofstream(result.tracks) << nlohmann::json{{"type", "FeatureCollection"},
                                                 {"name", "regolith simulated tracks"},
                                                 {"body_crs", o.site.body_crs},
                                                 {"features", features}}
                                      .dump()
                               << "\n";
  // The spec beside the logs makes the folder a dataset: `--data <out>/logs` just works.
  const auto spec = classifier::simulatorSpec(".", site->classNames(), o.rover.wheels,
                                              o.rover.rate_hz);
  if (auto s = classifier::writeSpec(spec, (out / "logs" / "dataset.yaml").string(), "."); !s.ok())
    return s;
  return result;
}


absl::StatusOr<TrainResult> train(const TrainCommand& c, std::ostream& progress) {
  auto loaded = loadParts(c.data, c.root, c.input_set, nullptr, c.windows, c.split, std::nullopt);
  if (!loaded.ok()) return loaded.status();
  auto& l = *loaded;
  const auto& classes = l.dataset.class_names;
  progress << absl::StrFormat(
      "  data: %d recordings, windows train %d / validation %d / test %d (%d mixed dropped)\n",
      l.dataset.recordings.size(), l.parts.train.count, l.parts.validation.count,
      l.parts.test.count, l.parts.dropped_mixed);
  for (const auto& [name, batch] :
       {std::pair<const char*, const classifier::WindowBatch*>{"train", &l.parts.train},
        {"validation", &l.parts.validation},
        {"test", &l.parts.test}}) {
    const auto counts = classCounts(*batch, l.dataset.class_names.size());
    progress << absl::StrFormat("    %-10s", name);
    for (std::size_t k = 0; k < counts.size(); ++k)
      progress << ' ' << l.dataset.class_names[k] << ' ' << counts[k];
    progress << '\n';
  }
  auto model = classifier::TerrainClassifier::create(
      c.model, static_cast<int>(l.channels.size()), c.windows.window_samples,
      static_cast<int>(classes.size()), c.training.seed);
  if (!model.ok()) return model.status();
  auto report = model->train(
      l.parts.train, l.parts.validation, c.training,
      [&](const classifier::EpochReport& e, int total) {
        const int width = 20, done = width * e.epoch / total;
        const std::string member =
            c.model.uq_method == "ensemble"
                ? absl::StrFormat("member %d/%d ", e.member + 1, c.model.ensemble_members)
                : "";
        progress << absl::StrFormat(
            "  %sepoch %2d/%d [%s%s] loss %.4f  val loss %.4f  val acc %.3f  lr %.2g\n", member,
            e.epoch, total, std::string(done, '#'), std::string(width - done, '.'), e.train_loss,
            e.validation_loss, e.validation_accuracy, e.learning_rate);
        progress.flush();
      });
  if (!report.ok()) return report.status();
  progress << absl::StrFormat(
      "  trained in %.1f s (%.0f windows/s); temperature %.3f (validation NLL %.4f -> %.4f)\n",
      report->seconds, report->windows_per_second, report->temperature,
      report->validation_nll_before_temperature, report->validation_nll_after_temperature);
  auto prediction = model->predict(l.parts.test);
  if (!prediction.ok()) return prediction.status();
  TrainResult result;
  result.report = *report;
  result.class_names = classes;
  result.test = classifier::computeMetrics(*prediction, l.parts.test.labels,
                                           static_cast<int>(classes.size()));
  result.train_windows = static_cast<std::size_t>(l.parts.train.count);
  result.validation_windows = static_cast<std::size_t>(l.parts.validation.count);
  result.test_windows = static_cast<std::size_t>(l.parts.test.count);

  auto info = bundleInfo(c, l, model->spec(), result.test, *report);
  // Novel terrain: scored against validation windows (known terrain, never used to fit
  // weights), so about 5 % of them are flagged.
  if (l.parts.validation.count > 0) {
    auto validation = model->predict(l.parts.validation);
    if (!validation.ok()) return validation.status();
    const auto& h = validation->predictive_entropy;
    auto train_features = model->features(l.parts.train.data.data(), l.parts.train.count);
    if (!train_features.ok()) return train_features.status();
    auto validation_features =
        model->features(l.parts.validation.data.data(), l.parts.validation.count);
    if (!validation_features.ok()) return validation_features.status();
    auto novelty = classifier::NoveltyModel::fit(
        l.parts.train, l.parts.validation, std::vector<double>(h.data(), h.data() + h.size()),
        static_cast<int>(classes.size()), 0.05, &*train_features, &*validation_features);
    if (!novelty.ok()) return novelty.status();
    info.novelty = std::move(*novelty);
    progress << absl::StrFormat(
        "  novelty: terrain density over %d classes, feature density over %d network features "
        "and entropy; 5 %% of validation flagged\n",
        info.novelty->density->classesKept(), info.novelty->feature_density->dims());
  }
  classifier::ModelBundle bundle(std::move(info), std::move(*model));
  if (auto s = bundle.save(c.out_dir); !s.ok()) return s;
  return result;
}

absl::StatusOr<nlohmann::json> crossValidate(const TrainCommand& c, std::ostream& progress) {
  if (c.split.folds < 2) return absl::InvalidArgumentError("cross-validation needs --folds >= 2");
  std::vector<double> accuracy, f1, ece, auroc, auroc_mi;
  nlohmann::json folds = nlohmann::json::array();
  std::vector<std::string> classes;
  for (int k = 0; k < c.split.folds; ++k) {
    progress << absl::StrFormat("fold %d/%d (%s split)\n", k + 1, c.split.folds,
                                classifier::splitByName(c.split.by));
    TrainCommand fold = c;
    fold.split.fold = k;
    fold.out_dir = (fs::path(c.out_dir) / absl::StrCat("fold-", k)).string();
    auto r = train(fold, progress);
    if (!r.ok()) return r.status();
    printMetrics(progress, r->test, r->class_names);
    classes = r->class_names;
    accuracy.push_back(r->test.accuracy);
    f1.push_back(r->test.f1_weighted);
    ece.push_back(r->test.ece_top_label);
    auroc.push_back(r->test.auroc_error_entropy);
    auroc_mi.push_back(r->test.auroc_error_mutual_information);
    folds.push_back(metricsJson(r->test, r->class_names));
  }
  const auto meanStd = [](const std::vector<double>& v) {
    double m = 0, s = 0;
    for (double x : v) m += x;
    m /= static_cast<double>(v.size());
    for (double x : v) s += (x - m) * (x - m);
    return std::pair{m, std::sqrt(s / static_cast<double>(v.size()))};
  };
  const auto [am, as] = meanStd(accuracy);
  const auto [fm, fs_] = meanStd(f1);
  const auto [em, es] = meanStd(ece);
  const auto [um, us] = meanStd(auroc);
  const auto [mm, ms] = meanStd(auroc_mi);
  progress << absl::StrFormat(
      "cross-validation over %d folds (%s): accuracy %.3f ± %.3f, weighted F1 %.3f ± %.3f, ECE "
      "%.3f ± %.3f, AUROC(entropy -> error) %.3f ± %.3f, AUROC(MI -> error) %.3f ± %.3f\n",
      c.split.folds, classifier::splitByName(c.split.by), am, as, fm, fs_, em, es, um, us, mm, ms);
  nlohmann::json out = {{"folds", c.split.folds},
                        {"split_by", classifier::splitByName(c.split.by)},
                        {"accuracy_mean", am},
                        {"accuracy_std", as},
                        {"f1_weighted_mean", fm},
                        {"f1_weighted_std", fs_},
                        {"ece_top_label_mean", em},
                        {"ece_top_label_std", es},
                        {"auroc_error_entropy_mean", um},
                        {"auroc_error_entropy_std", us},
                        {"auroc_error_mutual_information_mean", mm},
                        {"auroc_error_mutual_information_std", ms},
                        {"per_fold", folds}};
  std::ofstream(fs::path(c.out_dir) / "cv.json") << out.dump(2) << "\n";
  return out;
}

absl::StatusOr<EvalResult> evaluate(const std::string& model_dir, const std::string& data,
                                    const std::string& root,
                                    const classifier::SplitOptions& split) {
  auto bundle = classifier::ModelBundle::load(model_dir);
  if (!bundle.ok()) return bundle.status();
  const auto& info = bundle->info();
  auto loaded =
      loadParts(data, root, "", &info.input_channels, info.windows, split, info.normalizer);
  if (!loaded.ok()) return loaded.status();
  // Every class of the model must be in the dataset; the dataset's others are unseen terrain.
  const auto& names = loaded->dataset.class_names;
  std::vector<int> to_model(names.size(), -1);
  for (std::size_t d = 0; d < names.size(); ++d) {
    const auto it = std::find(info.class_names.begin(), info.class_names.end(), names[d]);
    if (it != info.class_names.end()) to_model[d] = static_cast<int>(it - info.class_names.begin());
  }
  for (const auto& c : info.class_names) {
    if (std::find(names.begin(), names.end(), c) == names.end()) {
      return absl::FailedPreconditionError(absl::StrCat(
          "the model's class '", c, "' is not in the dataset (", model_dir, ")"));
    }
  }
  if (std::abs(loaded->spec.rate_hz - info.sample_rate_hz) > 1e-9) {
    return absl::FailedPreconditionError(absl::StrCat("the dataset's rate ", loaded->spec.rate_hz,
                                                      " Hz differs from the model's ",
                                                      info.sample_rate_hz, " Hz"));
  }
  // With unseen classes in the dataset its split differs from the model's (other strata, other
  // recordings), so known terrain comes from the split of the model's own classes — the one it
  // was trained on, no training window among them — and unseen terrain from this dataset's test
  // part (never trained on, whatever the split).
  const bool has_unseen = std::find(to_model.begin(), to_model.end(), -1) != to_model.end();
  std::optional<Loaded> own;
  if (has_unseen) {
    auto l = loadParts(data, root, "", &info.input_channels, info.windows, split, info.normalizer,
                       &info.class_names);
    if (!l.ok()) return l.status();
    own = std::move(*l);
  }
  struct Pick {
    const Loaded* from;
    int index;  // in from->parts.test
  };
  std::vector<Pick> picks;
  const Loaded& known_source = own ? *own : *loaded;
  for (int i = 0; i < known_source.parts.test.count; ++i) picks.push_back({&known_source, i});
  if (own) {
    for (int i = 0; i < loaded->parts.test.count; ++i) {
      if (to_model[static_cast<std::size_t>(loaded->parts.test.labels[i])] < 0)
        picks.push_back({&*loaded, i});
    }
  }
  classifier::WindowBatch batch;
  batch.count = static_cast<int>(picks.size());
  batch.channels = loaded->parts.test.channels, batch.window = loaded->parts.test.window;
  const std::size_t stride = static_cast<std::size_t>(batch.channels) * batch.window;
  batch.data.resize(stride * picks.size());
  for (std::size_t k = 0; k < picks.size(); ++k) {
    const float* src = picks[k].from->parts.test.window_data(picks[k].index);
    std::copy(src, src + stride, batch.data.begin() + static_cast<std::ptrdiff_t>(k * stride));
  }
  auto prediction = bundle->predict(batch.data.data(), batch.count);
  if (!prediction.ok()) return prediction.status();
  EvalResult result;
  result.class_names = info.class_names;
  std::vector<int> known;
  std::vector<bool> unseen_flags;
  const auto span = info.windows.span();
  for (std::size_t k = 0; k < picks.size(); ++k) {
    const Loaded& from = *picks[k].from;
    const auto& name = from.dataset.class_names[static_cast<std::size_t>(
        from.parts.test.labels[static_cast<std::size_t>(picks[k].index)])];
    const auto it = std::find(info.class_names.begin(), info.class_names.end(), name);
    result.labels.push_back(name);
    unseen_flags.push_back(it == info.class_names.end());
    if (it != info.class_names.end()) {
      known.push_back(static_cast<int>(k));
      result.windows.labels.push_back(static_cast<int>(it - info.class_names.begin()));
    }
    const auto& w = from.parts.test_windows[static_cast<std::size_t>(picks[k].index)];
    const auto& rec = from.dataset.recordings[w.recording];
    result.origins.push_back({rec.name, rec.time_ns[static_cast<std::size_t>(w.start)],
                              rec.time_ns[static_cast<std::size_t>(w.start + span - 1)]});
  }
  if (known.empty()) {
    return absl::FailedPreconditionError("the test part holds no window of the model's classes");
  }
  result.windows.prediction = classifier::selectWindows(*prediction, known);
  result.metrics = classifier::computeMetrics(result.windows.prediction, result.windows.labels,
                                              static_cast<int>(info.class_names.size()));
  if (known.size() < unseen_flags.size()) {
    UnseenTerrain u;
    for (std::size_t d = 0; d < names.size(); ++d) {
      if (to_model[d] < 0) u.classes.push_back(names[d]);
    }
    u.windows = static_cast<int>(unseen_flags.size() - known.size());
    const auto& h = prediction->predictive_entropy;
    const auto& mi = prediction->mutual_information;
    u.auroc_entropy = classifier::auroc(std::vector<float>(h.data(), h.data() + h.size()), unseen_flags);
    u.auroc_mutual_information =
        classifier::auroc(std::vector<float>(mi.data(), mi.data() + mi.size()), unseen_flags);
    const auto& ns = prediction->novelty_score;
    if (ns.size() > 0) {
      u.auroc_novelty =
          classifier::auroc(std::vector<float>(ns.data(), ns.data() + ns.size()), unseen_flags);
      int flagged = 0;
      for (std::size_t k = 0; k < unseen_flags.size(); ++k)
        flagged += unseen_flags[k] && classifier::isNovel(ns[static_cast<Eigen::Index>(k)]);
      u.flagged_share = static_cast<double>(flagged) / u.windows;
    }
    result.unseen = u;
  }
  result.all = std::move(*prediction);
  return result;
}

nlohmann::json unseenJson(const UnseenTerrain& u) {
  return {{"classes", u.classes},
          {"windows", u.windows},
          {"auroc_entropy", u.auroc_entropy},
          {"auroc_mutual_information", u.auroc_mutual_information},
          {"auroc_novelty", u.auroc_novelty ? nlohmann::json(*u.auroc_novelty) : nlohmann::json()},
          {"flagged_share", u.flagged_share ? nlohmann::json(*u.flagged_share) : nlohmann::json()}};
}

absl::StatusOr<nlohmann::json> summariseDataset(const std::string& data, const std::string& root,
                                                const telemetry::WindowSpec& windows,
                                                const classifier::SplitOptions& split,
                                                std::ostream& out) {
  auto loaded = loadParts(data, root, "fused", nullptr, windows, split, std::nullopt);
  if (!loaded.ok()) return loaded.status();
  const auto& l = *loaded;
  const auto& report = l.dataset.report;
  const auto& classes = l.dataset.class_names;
  out << absl::StrFormat(
      "dataset %s (%s, %.0f Hz clock), root %s\n", l.spec.source,
      l.spec.layout == classifier::Layout::kClassFolders ? "class-folders" : "labelled-csv",
      l.spec.rate_hz, l.spec.root);
  out << absl::StrFormat("  %-24s %-12s %9s %9s", "recording", "label", "seconds", "idle s");
  for (const auto& s : l.spec.streams) out << absl::StrFormat(" %10s", s.name + " Hz");
  out << "\n";
  nlohmann::json recordings = nlohmann::json::array();
  double total = 0;
  for (const auto& r : report.recordings) {
    out << absl::StrFormat("  %-24s %-12s %9.1f %9.1f", r.name, r.label, r.duration_s,
                           r.idle_trimmed_s);
    nlohmann::json rates = nlohmann::json::object();
    for (const auto& s : r.streams) {
      out << absl::StrFormat(" %10.2f", s.median_rate_hz);
      rates[s.stream] = s.median_rate_hz;
    }
    out << "\n";
    total += r.duration_s;
    recordings.push_back({{"name", r.name},
                          {"label", r.label},
                          {"duration_s", r.duration_s},
                          {"idle_trimmed_s", r.idle_trimmed_s},
                          {"rates_hz", rates}});
  }
  for (const auto& s : report.skipped) out << "  skipped " << s << "\n";
  // Policy: a recording (or trimmed segment) shorter than one window yields no window; it is
  // listed here rather than failing the dataset.
  std::vector<std::string> short_recordings;
  for (const auto& rec : l.dataset.recordings) {
    if (rec.sampleCount() < windows.span()) {
      short_recordings.push_back(rec.name);
      out << absl::StrFormat("  shorter than one window (%d samples): %s (%d samples)\n",
                             windows.span(), rec.name, rec.sampleCount());
    }
  }
  out << absl::StrFormat("  %d recordings, %.1f s in all, %.1f s idle trimmed\n",
                         report.recordings.size(), total, report.idle_trimmed_s);
  nlohmann::json balance = nlohmann::json::object();
  out << "  class balance:";
  for (std::size_t k = 0; k < classes.size(); ++k) {
    out << absl::StrFormat(" %s %.1f s", classes[k], report.class_seconds[k]);
    balance[classes[k]] = report.class_seconds[k];
  }
  out << "\n";
  nlohmann::json parts = nlohmann::json::object();
  out << absl::StrFormat(
      "  windows of %d samples, step %d, %.0f-s blocks (seed %d); %d mixed windows dropped\n",
      windows.window_samples, windows.step_samples, split.block_seconds, split.seed,
      l.parts.dropped_mixed);
  for (const auto& [name, batch] :
       {std::pair<const char*, const classifier::WindowBatch*>{"train", &l.parts.train},
        {"validation", &l.parts.validation},
        {"test", &l.parts.test}}) {
    const auto counts = classCounts(*batch, classes.size());
    out << absl::StrFormat("  %-10s %6d windows:", name, batch->count);
    nlohmann::json per_class = nlohmann::json::object();
    for (std::size_t k = 0; k < classes.size(); ++k) {
      out << absl::StrFormat(" %s %d", classes[k], counts[k]);
      per_class[classes[k]] = counts[k];
    }
    out << "\n";
    parts[name] = {{"windows", batch->count}, {"per_class", per_class}};
  }
  return nlohmann::json{
      {"spec", l.spec.source},     {"root", l.spec.root},
      {"rate_hz", l.spec.rate_hz}, {"recordings", recordings},
      {"skipped", report.skipped}, {"shorter_than_one_window", short_recordings},
      {"total_seconds", total},    {"idle_trimmed_s", report.idle_trimmed_s},
      {"class_seconds", balance},  {"mixed_windows_dropped", l.parts.dropped_mixed},
      {"windows", parts}};
}

nlohmann::json metricsJson(const classifier::ClassificationMetrics& m,
                           const std::vector<std::string>& classes) {
  const auto perClass = [&](const std::vector<double>& v) {
    nlohmann::json j = nlohmann::json::object();
    for (std::size_t k = 0; k < v.size(); ++k) j[classes[k]] = v[k];
    return j;
  };
  // NaN (an empty TP/TN/FP/FN group) is not JSON: such keys are null.
  const auto num = [](double v) {
    return std::isnan(v) ? nlohmann::json(nullptr) : nlohmann::json(v);
  };
  nlohmann::json j = {{"windows", m.windows},
                      {"accuracy", m.accuracy},
                      {"precision_per_class", perClass(m.precision_per_class)},
                      {"recall_per_class", perClass(m.recall_per_class)},
                      {"f1_per_class", perClass(m.f1_per_class)},
                      {"f1_weighted", m.f1_weighted},
                      {"ece_top_label", m.ece_top_label},
                      {"brier", m.brier},
                      {"nll", m.nll},
                      {"entropy_mean", m.entropy_mean},
                      {"mutual_info_mean", m.mutual_info_mean},
                      {"entropy_correct_mean", num(m.entropy_correct_mean)},
                      {"entropy_incorrect_mean", num(m.entropy_incorrect_mean)},
                      {"auroc_error_entropy", m.auroc_error_entropy},
                      {"auroc_error_mutual_information", m.auroc_error_mutual_information},
                      {"accuracy_at_90_coverage", m.accuracy_at_90_coverage},
                      {"accuracy_at_80_coverage", m.accuracy_at_80_coverage},
                      {"selected", m.selected},
                      {"confusion", m.confusion}};
  if (classes.size() == 2) {
    j["ece_binary"] = m.ece_binary;
    j["entropy_tp"] = num(m.entropy_tp);
    j["entropy_tn"] = num(m.entropy_tn);
    j["entropy_fp"] = num(m.entropy_fp);
    j["entropy_fn"] = num(m.entropy_fn);
  }
  return j;
}

void printMetrics(std::ostream& out, const classifier::ClassificationMetrics& m,
                  const std::vector<std::string>& classes) {
  out << absl::StrFormat(
      "  windows %d  accuracy %.3f  weighted F1 %.3f  ECE %.3f  entropy %.3f  MI %.4f\n", m.windows,
      m.accuracy, m.f1_weighted, m.ece_top_label, m.entropy_mean, m.mutual_info_mean);
  out << absl::StrFormat(
      "  Brier %.4f  NLL %.4f  AUROC(entropy -> error) %.3f  AUROC(MI -> error) %.3f  accuracy "
      "at 90%% / 80%% coverage %.3f / %.3f\n"
      "  %s\n",
      m.brier, m.nll, m.auroc_error_entropy, m.auroc_error_mutual_information,
      m.accuracy_at_90_coverage, m.accuracy_at_80_coverage,
      m.selected ? "selected: every class F1 >= 0.9 and mean entropy <= 0.1"
                 : "not selected (paper's rule)");
  for (std::size_t k = 0; k < classes.size(); ++k) {
    out << absl::StrFormat("    %-8s F1 %.3f  confusion", classes[k], m.f1_per_class[k]);
    for (int v : m.confusion[k]) out << ' ' << v;
    out << '\n';
  }
}

}  // namespace regolith::clients

namespace regolith::clients {

std::vector<std::string> tunableParameters() {
  std::vector<std::string> names = {"conv_layers", "lstm_layers", "layers",       "pool",
                                    "batch_size",  "dropout",     "learning_rate", "head",
                                    "dropout_at"};
  for (int k = 1; k <= 3; ++k) {
    for (const char* base : {"filters_", "kernel_", "lstm_units_"})
      names.push_back(absl::StrCat(base, k));
  }
  return names;
}

absl::StatusOr<std::string> scheduleText(double min_budget, double max_budget, double eta,
                                         int iterations) {
  auto brackets = tuning::hyperbandBrackets(min_budget, max_budget, eta);
  if (!brackets.ok()) return brackets.status();
  std::ostringstream out;
  out << absl::StrFormat("Hyperband brackets for budgets %.4g..%.4g, eta %.4g (%d brackets):\n",
                         min_budget, max_budget, eta, brackets->size());
  double cycle = 0;
  for (const auto& b : *brackets) {
    out << absl::StrFormat("  s = %d:", b.s);
    for (const auto& r : b.rungs) out << absl::StrFormat("  %d x %.2f", r.configs, r.budget);
    out << absl::StrFormat("   (%.1f epochs)\n", b.totalBudget());
    cycle += b.totalBudget();
  }
  double total = 0;
  int runs = 0;
  for (int i = 0; i < iterations; ++i) {
    const auto& b = tuning::bracketOfIteration(*brackets, i);
    total += b.totalBudget();
    for (const auto& r : b.rungs) runs += r.configs;
  }
  out << absl::StrFormat(
      "one cycle of all brackets: %.1f epochs; %d iterations: %d runs, %.1f epochs\n", cycle,
      iterations, runs, total);
  return out.str();
}

absl::StatusOr<nlohmann::json> tune(const TuneCommand& c, std::ostream& progress) {
  auto space = tuning::SearchSpace::paperSpace(c.train.model.architecture);
  if (!space.ok()) return space.status();
  if (!c.space_yaml.empty()) {
    space = tuning::SearchSpace::fromYaml(c.space_yaml, *space, tunableParameters());
    if (!space.ok()) return space.status();
  }
  {
    classifier::ModelSpec probe = c.train.model;
    if (auto s = classifier::validateModelSpec(probe, 1, c.train.windows.window_samples, 2);
        !s.ok()) {
      return s;
    }
  }
  auto loaded = loadParts(c.train.data, c.train.root, c.train.input_set, nullptr, c.train.windows,
                          c.train.split, std::nullopt);
  if (!loaded.ok()) return loaded.status();
  const Loaded& l = *loaded;
  progress << absl::StrFormat(
      "tune: %s + %s, %d channels, windows train %d / validation %d / test %d; %s, %d workers\n",
      c.train.model.architecture, c.train.model.uq_method, l.channels.size(), l.parts.train.count,
      l.parts.validation.count, l.parts.test.count, tuning::methodName(c.study.method),
      c.study.workers);
  if (l.parts.validation.count == 0)
    return absl::FailedPreconditionError("tune: the split leaves no validation windows");
  classifier::setLibTorchThreads(1);  // each evaluation single-threaded; workers run in parallel
  const int classes = static_cast<int>(l.dataset.class_names.size());
  const auto bundles = fs::path(c.study.out_dir) / "bundles";

  const tuning::Objective objective =
      [&](const tuning::Config& cfg,
          const tuning::RunContext& ctx) -> absl::StatusOr<tuning::RunOutcome> {
    classifier::ModelSpec spec = c.train.model;
    classifier::TrainOptions training = c.train.training;
    configureRun(cfg, ctx, spec, training);
    auto model =
        classifier::TerrainClassifier::create(spec, static_cast<int>(l.channels.size()),
                                              c.train.windows.window_samples, classes, ctx.seed);
    if (!model.ok()) return model.status();
    auto report = model->train(l.parts.train, l.parts.validation, training);
    if (!report.ok()) return report.status();
    double best = INFINITY, val_acc = 0;
    for (const auto& e : report->epochs) {
      if (e.validation_loss < best) best = e.validation_loss, val_acc = e.validation_accuracy;
    }
    auto prediction = model->predict(l.parts.test);
    if (!prediction.ok()) return prediction.status();
    const auto test = classifier::computeMetrics(*prediction, l.parts.test.labels, classes);
    tuning::RunOutcome out;
    out.loss = best;
    out.metrics = metricsJson(test, l.dataset.class_names);
    out.metrics["validation_accuracy"] = val_acc;
    out.metrics["epochs"] = training.epochs;
    out.metrics["train_seconds"] = report->seconds;
    if (ctx.max_budget) {
      TrainCommand tc = c.train;
      tc.training = training;
      auto info = bundleInfo(tc, l, model->spec(), test, *report);  // before the model moves
      classifier::ModelBundle bundle(std::move(info), std::move(*model));
      if (auto s = bundle.save((bundles / ctx.config_id).string()); !s.ok()) return s;
    }
    return out;
  };
  auto result = tuning::runStudy(*space, c.study, objective, progress);
  if (!result.ok()) return result.status();

  nlohmann::json summary = {{"method", tuning::methodName(c.study.method)},
                            {"architecture", c.train.model.architecture},
                            {"uq_method", c.train.model.uq_method},
                            {"inputs", c.train.input_set},
                            {"window", c.train.windows.window_samples},
                            {"step", c.train.windows.step_samples},
                            {"subsample", c.train.windows.stride},
                            {"max_budget", c.study.max_budget},
                            {"runs", result->runs.size()},
                            {"resumed_runs", result->resumed_runs},
                            {"total_epochs", result->total_epochs}};
  auto curve = nlohmann::json::array();
  for (const auto& [epochs, loss] : result->best_loss_vs_epochs) {
    curve.push_back({epochs, std::isfinite(loss) ? nlohmann::json(loss) : nlohmann::json(nullptr)});
  }
  summary["best_loss_vs_epochs"] = curve;
  if (result->incumbent >= 0) {
    const auto& r = result->runs[static_cast<std::size_t>(result->incumbent)];
    summary["incumbent"] = tuning::runJson(r);
    const auto incumbent = fs::path(c.study.out_dir) / "incumbent";
    std::error_code ec;
    fs::remove_all(incumbent, ec);
    fs::copy(bundles / r.config_id, incumbent, fs::copy_options::recursive, ec);
    if (ec) return absl::DataLossError(absl::StrCat(incumbent.string(), ": ", ec.message()));
    progress << absl::StrFormat("incumbent %s (validation loss %.4f, test accuracy %.3f) -> %s\n",
                                r.config_id, r.loss, r.metrics.value("accuracy", 0.0),
                                incumbent.string());
  }
  std::ofstream(fs::path(c.study.out_dir) / "summary.json") << summary.dump(2) << "\n";
  return summary;
}

}  // namespace regolith::clients

namespace regolith::clients {

absl::StatusOr<nlohmann::json> tuneGrid(const TuneCommand& base, const std::string& grid_yaml,
                                        std::ostream& progress) {
  YAML::Node g;
  try {
    g = YAML::LoadFile(grid_yaml);
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(grid_yaml, ": ", e.what()));
  }
  std::vector<TuneCommand> studies;
  try {
    const auto list = [&](const char* key, std::vector<std::string> fallback) {
      return g[key] ? g[key].as<std::vector<std::string>>() : fallback;
    };
    const auto inputs = list("inputs", {base.train.input_set});
    const auto uqs = list("uq", {base.train.model.uq_method});
    const auto archs = list("architectures", {base.train.model.architecture});
    std::vector<telemetry::WindowSpec> sequences;
    if (g["sequences"]) {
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
          return absl::InvalidArgumentError(absl::StrCat(
              grid_yaml, ": sequences[", row, "]: window, step and subsample must be >= 1"));
        }
        sequences.push_back(w);
        ++row;
      }
    } else {
      sequences.push_back(base.train.windows);
    }
    for (const auto& in : inputs) {
      for (const auto& uq : uqs) {
        for (const auto& arch : archs) {
          for (const auto& w : sequences) {
            TuneCommand t = base;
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
            if (auto sp = tuning::SearchSpace::paperSpace(arch); !sp.ok()) {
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
  auto finished = nlohmann::json::array();
  for (std::size_t i = 0; i < studies.size(); ++i) {
    progress << absl::StrFormat("=== study %d/%d: %s\n", i + 1, studies.size(),
                                fs::path(studies[i].study.out_dir).filename().string());
    auto summary = tune(studies[i], progress);
    if (!summary.ok()) {
      return absl::Status(summary.status().code(), absl::StrCat("study ", studies[i].study.out_dir,
                                                                ": ", summary.status().message()));
    }
    finished.push_back(fs::path(studies[i].study.out_dir).filename().string());
  }
  auto report = writeStudyReport(base.study.out_dir);
  if (!report.ok()) return report.status();
  progress << absl::StrFormat("report: %s/report.html (%d candidates, %d selected)\n",
                              base.study.out_dir, (*report)["candidates"].get<int>(),
                              (*report)["selected"].get<int>());
  (*report)["studies"] = finished;
  return *report;
}

}  // namespace regolith::clients
