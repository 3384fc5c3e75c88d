#pragma once
// The uncertainty-aware terrain network. LibTorch stays behind a pimpl: this header is safe to
// include anywhere.

#include <cstdint>
#include <functional>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/classifier/Uncertainty.h"
#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {

// Hyperparameters of the 1-D CNN (paper, Table 1): blocks of Conv1D -> [MC dropout] ->
// BatchNorm -> ReLU -> MaxPool, then a dense classifier on the flattened features.
struct ModelSpec {
  std::string architecture = "cnn";
  std::string uq_method = "mc-dropout";  // "none" or "mc-dropout"
  std::vector<int> filters = {32, 32};
  std::vector<int> kernels = {8, 5};
  int pool = 2;
  float dropout = 0.2f;  // MC dropout after the conv of the first two blocks (paper)
  int mc_samples = 10;   // M stochastic passes at inference
};

struct TrainOptions {
  int epochs = 10;
  int batch_size = 32;
  double learning_rate = 1e-2;  // Adam, paper default
  int patience = 5;             // early stopping on validation loss; best weights restored
  bool class_weighting = true;  // inverse class frequency in the loss
  std::uint64_t seed = 1;
  int threads = 0;  // 0: LibTorch default
};

struct EpochReport {
  int epoch = 0;
  double train_loss = 0;
  double validation_loss = 0;
  double validation_accuracy = 0;
};

struct TrainReport {
  std::vector<EpochReport> epochs;
  int best_epoch = 0;
  double seconds = 0;
};

using EpochCallback = std::function<void(const EpochReport&, int total_epochs)>;

class TerrainClassifier {
 public:
  // InvalidArgument when the spec cannot produce a network for this input shape.
  static absl::StatusOr<TerrainClassifier> create(const ModelSpec& spec, int channels,
                                                  int window_samples, int classes,
                                                  std::uint64_t seed);
  // Loads weights saved by save(); the spec and shape must match those of the saved network.
  static absl::StatusOr<TerrainClassifier> load(const std::string& weights_path,
                                                const ModelSpec& spec, int channels,
                                                int window_samples, int classes);

  TerrainClassifier(TerrainClassifier&&) noexcept;
  TerrainClassifier& operator=(TerrainClassifier&&) noexcept;
  ~TerrainClassifier();

  // Batches must be normalised and match the network's shape.
  absl::StatusOr<TrainReport> train(const WindowBatch& train, const WindowBatch& validation,
                                    const TrainOptions& options,
                                    const EpochCallback& on_epoch = {});

  // M stochastic passes (M = mc_samples, or 1 when the network is deterministic) run as one
  // batched forward pass with independent dropout masks per pass. `windows` is
  // [count, channels, window] normalised.
  absl::StatusOr<Prediction> predict(const float* windows, int count, int mc_samples) const;
  absl::StatusOr<Prediction> predict(const WindowBatch& batch) const;

  absl::Status save(const std::string& weights_path) const;

  const ModelSpec& spec() const;
  int channels() const;
  int windowSamples() const;
  int classes() const;
  bool stochastic() const;

 private:
  struct Impl;
  explicit TerrainClassifier(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace regolith::classifier
