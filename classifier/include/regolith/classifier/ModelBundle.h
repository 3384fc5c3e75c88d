#pragma once
// A model bundle is a directory:
//   bundle.yaml   format version, model spec, classes, input channels, rate, window, step,
//                 normalisation, metrics
//   weights.pt    network weights
// `regolith train` writes it; `regolith eval` and the server load it.

#include <map>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/classifier/Normalizer.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {

// 2: the model zoo (architectures, UQ methods, temperature); weights under member<E>.
inline constexpr int kBundleFormatVersion = 2;

// A window with this predictive entropy [nats] is novel terrain: above the threshold (never,
// without one). The one rule behind the server's flag and eval's predictions file.
inline bool isNovel(const std::optional<double>& threshold_nats, double predictive_entropy_nats) {
  return threshold_nats && predictive_entropy_nats > *threshold_nats;
}

struct BundleInfo {
  std::string model_id;
  ModelSpec spec;
  std::vector<std::string> class_names;
  std::vector<std::string> input_channels;  // column names, in network channel order
  double sample_rate_hz = 100.0;
  WindowSpec windows;
  Normalizer normalizer;
  std::map<std::string, double> metrics;
  // Predictive entropy [nats] above which a window counts as novel terrain (see
  // noveltyThreshold); none in bundles trained before it existed, whose estimates are never
  // flagged.
  std::optional<double> novelty_threshold_nats;

  // Whether a window with this predictive entropy is novel terrain for the model (isNovel).
  bool novel(double predictive_entropy_nats) const {
    return isNovel(novelty_threshold_nats, predictive_entropy_nats);
  }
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

  // Normalises copies of raw windows [count, channels, window] and predicts.
  absl::StatusOr<Prediction> predictRaw(const float* raw_windows, int count) const;

  const BundleInfo& info() const { return info_; }
  BundleInfo& mutableInfo() { return info_; }
  const TerrainClassifier& classifier() const { return classifier_; }

 private:
  BundleInfo info_;
  TerrainClassifier classifier_;
};

}  // namespace regolith::classifier
