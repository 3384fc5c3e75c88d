#include "regolith/clients/OfflineTools.h"

#include <filesystem>
#include <iomanip>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/Channels.h"
#include "regolith/classifier/LabelledCsv.h"
#include "regolith/classifier/ModelBundle.h"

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
  result.ground_truth = (out / "site.tif").string();
  if (auto s = site->writeGroundTruth(result.ground_truth); !s.ok()) return s;
  for (int t = 0; t < o.traverses; ++t) {
    const auto waypoints = sim::randomWaypoints(*site, o.waypoints_per_traverse, 8.0,
                                                o.site.seed * 1000 + o.rover.seed * 100 + t);
    sim::RoverOptions rover = o.rover;
    rover.seed = o.rover.seed * 7919 + t;
    auto rec = sim::simulateTraverse(*site, waypoints, rover);
    const auto path = (out / "logs" / absl::StrFormat("%s_%02d.csv", o.prefix, t)).string();
    if (auto s = classifier::writeLabelledCsv(path, rec, sim::Site::classNames()); !s.ok())
      return s;
    result.samples += static_cast<std::size_t>(rec.sampleCount());
    result.logs.push_back(path);
    progress << absl::StrFormat("  simulate [%d/%d] %s: %.0f s\n", t + 1, o.traverses, path,
                                rec.sampleCount() / rover.rate_hz);
  }
  return result;
}

absl::StatusOr<TrainResult> train(const TrainCommand& c, std::ostream& progress) {
  auto channels = classifier::inputChannels(c.input_set, c.wheels);
  if (!channels.ok()) return channels.status();
  auto recordings = classifier::loadLabelledDirectory(c.data_dir, c.class_names, c.rate_hz);
  if (!recordings.ok()) return recordings.status();
  classifier::DatasetOptions d;
  d.class_names = c.class_names;
  d.input_channels = *channels;
  d.rate_hz = c.rate_hz;
  d.windows = c.windows;
  d.split = c.split;
  auto data = classifier::prepareDataset(*recordings, d);
  if (!data.ok()) return data.status();
  progress << absl::StrFormat(
      "  data: %d recordings, windows train %d / validation %d / test %d (%d mixed dropped)\n",
      recordings->size(), data->train.count, data->validation.count, data->test.count,
      data->dropped_mixed);
  auto model = classifier::TerrainClassifier::create(
      c.model, static_cast<int>(channels->size()), c.windows.window_samples,
      static_cast<int>(c.class_names.size()), c.training.seed);
  if (!model.ok()) return model.status();
  auto report = model->train(
      data->train, data->validation, c.training, [&](const classifier::EpochReport& e, int total) {
        const int width = 20, done = width * e.epoch / total;
        progress << absl::StrFormat(
            "  epoch %2d/%d [%s%s] loss %.4f  val loss %.4f  val acc %.3f\n", e.epoch, total,
            std::string(done, '#'), std::string(width - done, '.'), e.train_loss, e.validation_loss,
            e.validation_accuracy);
        progress.flush();
      });
  if (!report.ok()) return report.status();
  auto prediction = model->predict(data->test);
  if (!prediction.ok()) return prediction.status();
  TrainResult result;
  result.report = *report;
  result.test = classifier::computeMetrics(*prediction, data->test.labels,
                                           static_cast<int>(c.class_names.size()));
  result.train_windows = static_cast<std::size_t>(data->train.count);
  result.validation_windows = static_cast<std::size_t>(data->validation.count);
  result.test_windows = static_cast<std::size_t>(data->test.count);

  classifier::BundleInfo info;
  info.model_id = absl::StrCat(c.model.architecture, "-", c.model.uq_method, "-", c.input_set, "-w",
                               c.windows.window_samples, "-s", c.training.seed);
  info.spec = c.model;
  info.class_names = c.class_names;
  info.input_channels = *channels;
  info.sample_rate_hz = c.rate_hz;
  info.windows = c.windows;
  info.normalizer = data->normalizer;
  info.metrics = {{"test_accuracy", result.test.accuracy},
                  {"test_f1_weighted", result.test.f1_weighted},
                  {"test_ece_top_label", result.test.ece_top_label},
                  {"test_entropy_mean", result.test.entropy_mean},
                  {"test_windows", static_cast<double>(result.test_windows)},
                  {"best_epoch", static_cast<double>(report->best_epoch)},
                  {"split_seed", static_cast<double>(c.split.seed)},
                  {"split_block_seconds", c.split.block_seconds}};
  classifier::ModelBundle bundle(std::move(info), std::move(*model));
  if (auto s = bundle.save(c.out_dir); !s.ok()) return s;
  return result;
}

absl::StatusOr<classifier::ClassificationMetrics> evaluate(const std::string& model_dir,
                                                           const std::string& data_dir,
                                                           const classifier::SplitOptions& split) {
  auto bundle = classifier::ModelBundle::load(model_dir);
  if (!bundle.ok()) return bundle.status();
  const auto& info = bundle->info();
  auto recordings =
      classifier::loadLabelledDirectory(data_dir, info.class_names, info.sample_rate_hz);
  if (!recordings.ok()) return recordings.status();
  classifier::DatasetOptions d;
  d.class_names = info.class_names;
  d.input_channels = info.input_channels;
  d.rate_hz = info.sample_rate_hz;
  d.windows = info.windows;
  d.split = split;
  d.fixed_normalizer = info.normalizer;
  auto data = classifier::prepareDataset(*recordings, d);
  if (!data.ok()) return data.status();
  const auto& test = data->test;
  auto prediction = bundle->classifier().predict(test);
  if (!prediction.ok()) return prediction.status();
  return classifier::computeMetrics(*prediction, test.labels,
                                    static_cast<int>(info.class_names.size()));
}

nlohmann::json metricsJson(const classifier::ClassificationMetrics& m,
                           const std::vector<std::string>& classes) {
  nlohmann::json f1 = nlohmann::json::object();
  for (std::size_t k = 0; k < m.f1_per_class.size(); ++k) f1[classes[k]] = m.f1_per_class[k];
  return {{"windows", m.windows},
          {"accuracy", m.accuracy},
          {"f1_per_class", f1},
          {"f1_weighted", m.f1_weighted},
          {"ece_top_label", m.ece_top_label},
          {"entropy_mean", m.entropy_mean},
          {"mutual_info_mean", m.mutual_info_mean},
          {"confusion", m.confusion}};
}

void printMetrics(std::ostream& out, const classifier::ClassificationMetrics& m,
                  const std::vector<std::string>& classes) {
  out << absl::StrFormat(
      "  windows %d  accuracy %.3f  weighted F1 %.3f  ECE %.3f  entropy %.3f  MI %.4f\n", m.windows,
      m.accuracy, m.f1_weighted, m.ece_top_label, m.entropy_mean, m.mutual_info_mean);
  for (std::size_t k = 0; k < classes.size(); ++k) {
    out << absl::StrFormat("    %-8s F1 %.3f  confusion", classes[k], m.f1_per_class[k]);
    for (int v : m.confusion[k]) out << ' ' << v;
    out << '\n';
  }
}

}  // namespace regolith::clients
