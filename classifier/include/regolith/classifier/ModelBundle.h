#pragma once
// A model bundle is a directory:
//   bundle.yaml   format version, model spec, classes, input channels, rate, window, step,
//                 normalisation, provenance (Provenance.h)
//   weights.pt    network weights
//   density.txt   the terrain density behind novelty scores (Novelty.h), when trained with one
// `regolith train` writes it; `regolith eval` and the server load it.

#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/classifier/DatasetSpec.h"
#include "regolith/classifier/Normalizer.h"
#include "regolith/classifier/Novelty.h"
#include "regolith/classifier/Provenance.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {

// 2: the model zoo (architectures, UQ methods, temperature); weights under member<E>.
inline constexpr int kBundleFormatVersion = 2;

// A window with this novelty score (NoveltyModel::score) is novel terrain. The one rule behind
// the server's flag and eval's predictions file.
inline bool isNovel(float novelty_score) { return novelty_score > 1.0f; }

struct BundleInfo {
  std::string model_id;
  ModelSpec spec;
  std::vector<std::string> class_names;
  std::vector<std::string> input_channels;  // column names, in network channel order
  double sample_rate_hz = 100.0;
  telemetry::WindowSpec windows;
  Normalizer normalizer;
  Provenance provenance;
  // How windows are scored for novel terrain; none in bundles trained before it existed,
  // whose estimates are never flagged. Bundles that stored only an entropy threshold
  // (`novelty_threshold_nats`) read as NoveltyModel::entropyOnly.
  std::optional<NoveltyModel> novelty;
  // The training data's standstill rule (the dataset spec's `idle`), kept when its speed
  // channels are all model inputs. The loader cut idle runs out of the training logs, so no
  // training window holds one; the server flags such a window instead of classifying it.
  // Empty speed_channels: windows are never idle.
  IdleTrimming idle;

  // `idle` over the network's input channels, in frames of the bundle's rate.
  telemetry::IdleRule idleRule() const;
};

class ModelBundle {
 public:
  ModelBundle(BundleInfo info, TerrainClassifier classifier);

  // FailedPrecondition for a missing file or an unsupported format version, InvalidArgument
  // for inconsistent contents — all at load time, naming the file.
  static absl::StatusOr<ModelBundle> load(const std::string& directory);
  // The bundle's description without its weights (same checks and errors as load()).
  static absl::StatusOr<BundleInfo> readInfo(const std::string& directory);
  absl::Status save(const std::string& directory) const;

  // Predicts normalised windows [count, channels, window]; with a novelty model the prediction
  // carries novelty scores.
  absl::StatusOr<Prediction> predict(const float* windows, int count) const;
  // Adds the novelty scores to a prediction of the same normalised windows (what predict()
  // does after the passes); nothing without a novelty model.
  absl::Status annotateNovelty(Prediction& prediction, const float* windows, int count) const;
  // Normalises copies of raw windows and predicts.
  absl::StatusOr<Prediction> predictRaw(const float* raw_windows, int count) const;

  const BundleInfo& info() const { return info_; }
  BundleInfo& mutableInfo() { return info_; }
  const TerrainClassifier& classifier() const { return classifier_; }
  // Serve in another precision than the bundle says (TerrainClassifier::setInferencePrecision);
  // save() then writes the new one.
  absl::Status setInferencePrecision(const std::string& precision);
  // Flag another share of validation windows (NoveltyModel::setFalseAlarm); FailedPrecondition
  // for a bundle without a novelty model. save() then writes the new threshold.
  absl::Status setNoveltyFalseAlarm(double share);

 private:
  BundleInfo info_;
  TerrainClassifier classifier_;
};

}  // namespace regolith::classifier
