#include "regolith/server/ModelRegistry.h"

#include <algorithm>
#include <filesystem>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "regolith/mapping/SnapshotLibrary.h"

namespace regolith::server {
namespace fs = std::filesystem;

absl::StatusOr<ModelInputs> ModelInputs::fromBundle(const classifier::BundleInfo& info) {
  auto layout = telemetry::ChannelLayout::providing(info.input_channels);
  if (!layout.ok()) {
    return absl::FailedPreconditionError(absl::StrCat("model input ", layout.status().message()));
  }
  ModelInputs in;
  in.layout = *layout;
  in.frame_rows = *layout->rowsOf(info.input_channels);  // the layout provides every one
  in.idle = info.idleRule();
  return in;
}

ModelRegistry::ModelRegistry(std::string library_dir, std::vector<std::string> class_names,
                             std::string inference_precision, double novelty_false_alarm)
    : library_dir_(std::move(library_dir)),
      class_names_(std::move(class_names)),
      inference_precision_(std::move(inference_precision)),
      novelty_false_alarm_(novelty_false_alarm) {}

absl::StatusOr<std::shared_ptr<const ActiveModel>> ModelRegistry::load(const std::string& name,
                                                                       const std::string& directory,
                                                                       double novelty_false_alarm) {
  auto bundle = classifier::ModelBundle::load(directory);
  if (!bundle.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("model '", name, "': ", bundle.status().message()));
  }
  if (bundle->info().class_names != class_names_) {
    return absl::FailedPreconditionError(absl::StrCat(
        "model '", name, "' predicts [", absl::StrJoin(bundle->info().class_names, ", "),
        "] but the map's catalogue is [", absl::StrJoin(class_names_, ", "), "]"));
  }
  if (inference_precision_ != "bundle") {
    if (auto s = bundle->setInferencePrecision(inference_precision_); !s.ok()) {
      return absl::FailedPreconditionError(absl::StrCat("model '", name, "': ", s.message()));
    }
  }
  // A share asked for this model must be honoured (a bundle without a novelty model or its
  // quantiles is an error, not a silent default); the server's applies where it can.
  const bool asked = novelty_false_alarm > 0;
  const double share = asked ? novelty_false_alarm : novelty_false_alarm_;
  if (share > 0 && (asked || bundle->info().novelty)) {
    if (auto s = bundle->setNoveltyFalseAlarm(share); !s.ok()) {
      return absl::FailedPreconditionError(
          asked ? absl::StrCat("novelty_false_alarm: model '", name, "': ", s.message())
                : absl::StrCat("model '", name, "': --novelty-false-alarm: ", s.message()));
    }
  }
  auto inputs = ModelInputs::fromBundle(bundle->info());
  if (!inputs.ok()) {
    return absl::FailedPreconditionError(
        absl::StrCat("model '", name, "': ", inputs.status().message()));
  }
  auto model = std::make_shared<ActiveModel>();
  model->name = name;
  model->bundle = std::make_shared<const classifier::ModelBundle>(std::move(*bundle));
  model->inputs = std::move(*inputs);
  std::lock_guard lock(mutex_);
  model->generation = ++generation_;
  active_ = model;
  return std::shared_ptr<const ActiveModel>(model);
}

absl::Status ModelRegistry::activatePath(const std::string& directory) {
  fs::path p = fs::path(directory).lexically_normal();
  if (p.filename().empty()) p = p.parent_path();
  return load(p.filename().string(), directory).status();
}

absl::StatusOr<std::shared_ptr<const ActiveModel>> ModelRegistry::activate(
    const std::string& name, double novelty_false_alarm) {
  using classifier::NoveltyModel;
  // 0 is the field's default (the server's share); anything else must be a settable share.
  if (novelty_false_alarm != 0 &&
      !(novelty_false_alarm >= NoveltyModel::kLowestFalseAlarmSetting &&
        novelty_false_alarm <= NoveltyModel::kHighestFalseAlarmSetting)) {
    return absl::InvalidArgumentError(
        absl::StrCat("novelty_false_alarm: ", novelty_false_alarm, " is outside [",
                     NoveltyModel::kLowestFalseAlarmSetting, ", ",
                     NoveltyModel::kHighestFalseAlarmSetting, "] (0: the server's share)"));
  }
  if (library_dir_.empty()) {
    return absl::FailedPreconditionError(
        "this server has no model library (start it with --model-dir)");
  }
  // The snapshot names' rule: one path component that cannot leave the library.
  if (auto s = mapping::SnapshotLibrary::validateName(name); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("name: ", s.message()));
  }
  const fs::path dir = fs::path(library_dir_) / name;
  if (!fs::is_directory(dir)) {
    return absl::NotFoundError(
        absl::StrCat("name: no model '", name, "' in the library ", library_dir_));
  }
  return load(name, dir.string(), novelty_false_alarm);
}

std::shared_ptr<const ActiveModel> ModelRegistry::active() const {
  std::lock_guard lock(mutex_);
  return active_;
}

absl::StatusOr<std::vector<ModelEntry>> ModelRegistry::list() const {
  std::vector<ModelEntry> out;
  const auto current = active();
  if (library_dir_.empty()) {
    if (current) out.push_back({current->name, current->bundle->info(), true});
    return out;
  }
  std::error_code ec;
  fs::directory_iterator it(library_dir_, ec);
  if (ec) {
    return absl::FailedPreconditionError(
        absl::StrCat("model library ", library_dir_, ": ", ec.message()));
  }
  for (const auto& entry : it) {
    const std::string name = entry.path().filename().string();
    if (!entry.is_directory() || !mapping::SnapshotLibrary::validateName(name).ok()) continue;
    auto info = classifier::ModelBundle::readInfo(entry.path().string());
    if (!info.ok()) continue;
    const bool active =
        current && current->name == name && current->bundle->info().model_id == info->model_id;
    out.push_back({name, std::move(*info), active});
  }
  std::sort(out.begin(), out.end(),
            [](const ModelEntry& a, const ModelEntry& b) { return a.name < b.name; });
  return out;
}

}  // namespace regolith::server
