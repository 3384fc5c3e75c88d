#pragma once
// The uncertainty-aware terrain network. LibTorch stays behind a pimpl: this header is safe to
// include anywhere.

#include <cstdint>
#include <functional>
#include <limits>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/classifier/ModelSpec.h"
#include "regolith/classifier/Uncertainty.h"
#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {

// Who runs the training steps: "native" (NativeTrainer: forward, backward and Adam written out
// for cnn, lstm and cnn-lstm on raw samples with dropout, uq none / mc-dropout and ensembles of
// them; the same mathematics as LibTorch's autograd, several times faster for these small
// networks, other dropout draws), "libtorch" (the modules and their autograd: every spec), or
// "auto" (native where it applies, else libtorch).
inline constexpr const char* kTrainers[] = {"auto", "native", "libtorch"};
// The arithmetic of the native trainer's convolution products: "fp32", or "bf16" (BF16
// operands, FP32 sums and FP32 weights, as mixed-precision training does; twice the
// multiply-adds per instruction on CPUs with AVX-512 BF16, which it needs). LibTorch's trainer
// is always FP32.
inline constexpr const char* kTrainingPrecisions[] = {"fp32", "bf16"};
// Where the augmentation's per-window channel offsets get their spread (TrainOptions):
// "uniform" (augment / 2 on every channel) or "measured" (each channel its own,
// withinClassLevelSpread of the training windows, ChannelLevels.h).
inline constexpr const char* kAugmentOffsets[] = {"uniform", "measured"};

// Defaults as `regolith train` uses them (README, "Choosing the defaults"; 30 epochs since
// session 20, 20 before); the paper's were Adam 1e-2 at a constant rate.
struct TrainOptions {
  int epochs = 30;
  int batch_size = 32;
  double learning_rate = 1e-3;  // Adam
  // Learning rate over the epochs: constant (the paper), or cosine annealing from
  // learning_rate down to learning_rate / 100 at the last epoch (per ensemble member).
  bool cosine_schedule = true;
  // The cosine schedule's length [epochs], when training stops before its end: 0 = epochs. A
  // network retrained for a run's best epoch count keeps that run's learning rates (`regolith
  // fit`): annealed to lr / 100 over the best epochs alone, it would be another network than
  // the one that epoch count was chosen for. >= epochs.
  int schedule_epochs = 0;
  // An ensemble's epochs per member, each in [1, epochs], in place of `epochs` (empty: every
  // member runs `epochs`): a retraining repeats each member's own best epoch
  // (TrainReport::member_best_epochs), which differ where the validation curve is noisy.
  std::vector<int> member_epochs;
  // Early stopping on validation loss. The default, the epoch count, never stops the cosine
  // schedule early.
  int patience = 30;
  // Restore the best validation epoch's weights (true), or keep the last epoch's, so that the
  // validation part serves the temperature alone (false; README, "Choosing the defaults":
  // less accurate and less calibrated on Vulpi).
  bool keep_best_epoch = true;
  // Which epoch is best: the middle one of the best_epoch_window (odd) consecutive epochs with
  // the lowest mean validation loss, windows cut short at either end of training; 1: the epoch
  // with the lowest loss itself. A small validation part (a few held-out recordings) has a
  // noisy curve whose single lowest epoch can be luck. Early stopping still counts from the
  // lowest loss itself.
  int best_epoch_window = 1;
  // Average each member's weights over its last N epochs instead (stochastic weight averaging
  // on the cosine schedule's tail, Izmailov et al. 2018), BatchNorm's running statistics then
  // recomputed for the averaged weights over the training windows; keep_best_epoch does not
  // apply. Fewer epochs run (early stopping): all of them. 0: off.
  int average_last_epochs = 0;
  // Recompute BatchNorm's running statistics over the training windows for the weights kept
  // ("precise BN", Wu & Johnson 2021): the running statistics are a moving average with
  // momentum 0.1, so mostly over the last 10-20 batches, a noisy estimate of the population's.
  // Always on with average_last_epochs.
  bool precise_batch_norm = false;
  bool class_weighting = true;  // inverse class frequency in the loss
  // With class_weighting, class c weighs (N / (K n_c))^class_weight_power in the loss: 1 is the
  // inverse frequency, 0.5 its square root (a small class counts less), 0 no weight at all.
  double class_weight_power = 1.0;
  double gradient_clip = 5.0;   // max global L2 norm of the gradient; 0 = off
  bool fit_temperature = true;  // temperature scaling on the validation windows
  // A prior on the temperature, log T ~ N(0, sigma^2), against a validation NLL weighted as one
  // observation per split unit (WindowBatch::units: a unit's overlapping windows are near copies
  // of one another). With few units, e.g. three held-out recordings without an error, the fit
  // stays near T = 1 instead of sharpening every pass to its bound; with many it is the plain
  // maximum-likelihood fit. 0: no prior.
  double temperature_prior_sigma = 2.0;
  // Training-time augmentation of each batch, of strength a (0: off): every window's channels
  // get a gain 1 + a N(0, 1) and an offset a/2 N(0, 1) (in normalised units), and every sample
  // noise a/2 N(0, 1) -- the shifts a new recording (another robot's sensors, their bias and
  // mounting) brings.
  double augment = 0;
  // The gain's spread on its own (< 0: `augment`, as above; 0: offsets and noise only, which
  // keeps the amplitude that tells terrains apart on robots whose classes differ in it).
  double augment_gain = -1;
  // The per-sample noise's spread on its own (< 0: a/2, as above; 0: gains and offsets only, the
  // per-recording shifts without blurring fine texture).
  double augment_noise = -1;
  // The offsets' spread (kAugmentOffsets): "uniform" as above, or "measured": channel c's offset
  // is s_c N(0, 1), s_c how far c's level moves between the training part's split units of one
  // class, so a channel whose level tells terrains apart is barely shifted. "measured" augments
  // at augment = 0 too, with offsets alone unless augment_gain / augment_noise are set.
  std::string augment_offsets = "uniform";
  // With "measured": channel c's offset is augment_offset_scale s_c N(0, 1) (1: the measured
  // spread itself; less keeps some of the recording-specific levels that a split by blocks
  // rewards).
  double augment_offset_scale = 1.0;
  // With "measured" and an ensemble: member e's scale in place of augment_offset_scale, one per
  // member (empty: every member's is augment_offset_scale). Members that read the recordings'
  // levels and members that may not disagree where a drive's levels are unlike training's.
  std::vector<double> member_offset_scales;
  std::uint64_t seed = 1;
  int threads = 0;                          // 0: LibTorch default
  std::string trainer = "auto";             // see kTrainers
  std::string training_precision = "fp32";  // see kTrainingPrecisions
};

struct EpochReport {
  int member = 0;  // ensemble member (0 otherwise)
  int epoch = 0;
  double train_loss = 0;
  double validation_loss = 0;
  double validation_accuracy = 0;
  double learning_rate = 0;  // Adam's during the epoch
};

// The range train() searches the temperature in.
inline constexpr double kMinTemperature = 0.05, kMaxTemperature = 20.0;

struct TrainReport {
  std::vector<EpochReport> epochs;
  int best_epoch = 0;                   // of the last member (TrainOptions::best_epoch_window)
  std::vector<int> member_best_epochs;  // each member's, in member order
  // Epochs whose weights the last member averages (TrainOptions::average_last_epochs), and its
  // validation loss with them (before the temperature; NaN with nothing held out); 0 / NaN
  // without averaging.
  int averaged_epochs = 0;
  double averaged_validation_loss = std::numeric_limits<double>::quiet_NaN();
  double temperature = 1.0;
  double validation_nll_before_temperature = 0, validation_nll_after_temperature = 0;
  // The fit's objective was as low at kMinTemperature as at the fit: the validation windows have
  // too few errors to calibrate on (the fit sharpens every pass to a near one-hot vote), even
  // against the prior.
  bool temperature_at_lower_bound = false;
  double seconds = 0;
  double windows_per_second = 0;  // training windows processed per second, all epochs
  // The per-channel offset spreads that augment_offsets "measured" drew with [normalised
  // units], in the input's channel order; empty otherwise. With member_offset_scales, the
  // measured spread itself (member e drew with it times its scale).
  std::vector<double> augment_offset_spread;
  // Who ran the steps: "native" or "libtorch", or "native,libtorch" for an ensemble whose
  // members differ (a spectrogram member trains in LibTorch).
  std::string trainer;
};

using EpochCallback = std::function<void(const EpochReport&, int total_epochs)>;

// Whether training_precision "bf16" can run here (the CPU and this build have AVX-512 BF16).
bool bf16TrainingSupported();

// LibTorch's intra-op thread count for the whole process (benchmarks, servers), and the
// OpenBLAS pool's under it when OpenBLAS is the BLAS in use. The fast path is always
// single-threaded per call.
void setLibTorchThreads(int threads);
// LibTorch's intra-op thread count now, to restore after a stretch of single-threaded runs.
int libTorchThreads();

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

  // Batches must be normalised and match the network's shape. An empty validation batch holds
  // nothing out (a final fit on all the data): epochs are judged by their training loss and no
  // temperature is fitted.
  absl::StatusOr<TrainReport> train(const WindowBatch& train, const WindowBatch& validation,
                                    const TrainOptions& options,
                                    const EpochCallback& on_epoch = {});

  // M stochastic passes (M = mc_samples; E for ensembles; 1 when deterministic) run as one
  // batched forward pass with independent masks/perturbations per pass. `windows` is
  // [count, channels, window] normalised.
  absl::StatusOr<Prediction> predict(const float* windows, int count, int mc_samples) const;
  absl::StatusOr<Prediction> predict(const WindowBatch& batch) const;

  // What the network's head sees, one deterministic pass (no dropout or noise; the first
  // member of an ensemble): [count, features] for normalised windows, for the novelty model's
  // feature density.
  absl::StatusOr<FeatureMatrix> features(const float* windows, int count) const;

  // cnn / lstm / cnn-lstm with none or mc-dropout, and ensembles of such members (one fast
  // network per member), predict through FastNetwork (same outputs, several times faster);
  // disable to use the LibTorch modules, e.g. to compare them.
  void setFastInference(bool enabled);
  bool usesFastInference() const;

  // The spec's inference_precision ("fp32", "int16" or "bf16", kInferencePrecisions), for a bundle
  // written as one and served as the other. InvalidArgument for another name.
  absl::Status setInferencePrecision(const std::string& precision);
  // The precision predictions actually run in: "int16" or "bf16" only through the fast path,
  // on a model with layers that have such a kernel, on a vector unit that has it; else "fp32".
  std::string inferencePrecision() const;

  // The softmax temperature of every pass, as train() fits it on validation: for a model
  // calibrated on windows it was not trained on by another run (regolith fit). InvalidArgument
  // unless > 0 and finite.
  absl::Status setTemperature(float temperature);

  // Restarts the random stream of the stochastic passes, for reproducible predictions.
  void seedInference(std::uint64_t seed) const;

  absl::Status save(const std::string& weights_path) const;

  const ModelSpec& spec() const;  // temperature included once fitted
  int channels() const;
  int windowSamples() const;
  int classes() const;
  int featureCount() const;  // columns of features()
  bool stochastic() const;

 private:
  struct Impl;
  explicit TerrainClassifier(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace regolith::classifier
