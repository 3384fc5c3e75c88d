#pragma once
// The model the server classifies with, and the library of bundles it can switch to without a
// restart. A switch swaps one shared pointer: windows already queued finish on the model they
// were cut for, and every estimate names the model that produced it.

#include <cstdint>
#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/telemetry/ChannelLayout.h"
#include "regolith/telemetry/Windowing.h"

namespace regolith::server {

// What a model needs from a stream, derived from its bundle's input channels.
struct ModelInputs {
  // The frame the stream's samples are aligned into: the IMU and / or the wheels the model reads.
  telemetry::ChannelLayout layout{false, 0};
  std::vector<int> frame_rows;  // model channel c = aligned frame value frame_rows[c]
  telemetry::IdleRule idle;     // standstill, over model channels

  bool needsImu() const { return layout.hasImu(); }
  bool needsJoints() const { return layout.wheels() > 0; }
  bool operator==(const ModelInputs& o) const {
    return layout == o.layout && frame_rows == o.frame_rows && idle == o.idle;
  }

  // FailedPrecondition naming a channel telemetry does not carry.
  static absl::StatusOr<ModelInputs> fromBundle(const classifier::BundleInfo& info);
};

struct ActiveModel {
  std::string name;  // the bundle's directory name in the library (or the path given at start)
  std::shared_ptr<const classifier::ModelBundle> bundle;
  ModelInputs inputs;
  std::uint64_t generation = 0;  // 1 for the first model, +1 per switch
};

struct ModelEntry {
  std::string name;
  classifier::BundleInfo info;
  bool active = false;
};

class ModelRegistry {
 public:
  // `library_dir`: a directory of bundle directories (may be empty: no switching). `class_names`:
  // the map catalogue's classes, which every model must predict, in that order.
  // `inference_precision`: "bundle" keeps each bundle's own, "fp32", "int16" or "bf16"
  // overrides it. `novelty_false_alarm` > 0 moves every loaded model's novelty threshold to flag
  // that share of its validation windows (a bundle without a novelty model flags nothing still).
  ModelRegistry(std::string library_dir, std::vector<std::string> class_names,
                std::string inference_precision = "bundle", double novelty_false_alarm = 0);

  // Loads a bundle directory given by path (at start-up) and makes it active.
  absl::Status activatePath(const std::string& directory);
  // Loads `name` from the library and makes it active. InvalidArgument for a name that is not a
  // plain directory name (no path can escape the library), NotFound for an unknown one,
  // FailedPrecondition without a library or when the bundle is unusable (classes, channels).
  // `novelty_false_alarm` > 0 sets this model's operating point instead of the server's (a
  // share in [NoveltyModel::kLowestFalseAlarmSetting, kHighestFalseAlarmSetting], else
  // InvalidArgument); FailedPrecondition when the bundle has no novelty model or no quantiles
  // to move its threshold by. The error names the request's field, novelty_false_alarm.
  absl::StatusOr<std::shared_ptr<const ActiveModel>> activate(const std::string& name,
                                                              double novelty_false_alarm = 0);

  std::shared_ptr<const ActiveModel> active() const;
  // Every bundle in the library, by name; bundles that cannot be read are skipped.
  absl::StatusOr<std::vector<ModelEntry>> list() const;
  const std::string& libraryDir() const { return library_dir_; }

 private:
  // `novelty_false_alarm` > 0: a share asked for this model (LoadModel); 0: the server's.
  absl::StatusOr<std::shared_ptr<const ActiveModel>> load(const std::string& name,
                                                          const std::string& directory,
                                                          double novelty_false_alarm = 0);

  std::string library_dir_;
  std::vector<std::string> class_names_;
  std::string inference_precision_;
  double novelty_false_alarm_ = 0;
  mutable std::mutex mutex_;
  std::shared_ptr<const ActiveModel> active_;
  std::uint64_t generation_ = 0;
};

}  // namespace regolith::server
