#pragma once
// Novel terrain: windows unlike those a model was trained on. Several signals, because each
// alone misses cases (README, "Novel terrain"):
//   - the classifier's predictive entropy: high where the window sits between known classes;
//   - a terrain density: a Gaussian per known class (QDA) over each window's *signature* —
//     per-channel mean, log spread and log energy in eight frequency bands of the normalised
//     window. High where the window is far from every class the model knows, which the network
//     may still label with confidence (it only learnt to separate the known classes);
//   - a feature density over the network's own features (FeatureDensity);
//   - a waveform model: how much of the window's variation known terrain's short waveforms
//     cannot reproduce (WaveformModel), ranked among validation windows of the predicted class.
// Each signal becomes the share of validation windows (known terrain, never trained on) that
// score lower. The shares are combined (NoveltyCombination) into one statistic, and the novelty
// score is that statistic over the threshold that `false_alarm` of validation windows exceed.
// A window is novel when its score is above 1.

#include <Eigen/Core>
#include <cstdint>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Uncertainty.h"
#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {

// Values per channel in a window signature: mean, log spread, 8 band energies.
inline constexpr int kSignatureBands = 8;
inline constexpr int kSignaturePerChannel = 2 + kSignatureBands;

// The signature of one normalised window laid out [channels, samples]; `out` holds
// channels * kSignaturePerChannel values. Bands split [1, samples / 2] FFT bins evenly, so they
// are fractions of the Nyquist rate whatever the rate.
void windowSignature(const float* window, int channels, int samples, double* out);
// Names of the signature's values for these channels, in windowSignature's order:
// "<channel>_mean", "<channel>_log_spread", "<channel>_band_<b>" (b from 0, lowest first).
std::vector<std::string> signatureNames(const std::vector<std::string>& channels);

// The empirical distribution of a score over known terrain, kept as 101 quantiles.
class ScoreQuantiles {
 public:
  ScoreQuantiles() = default;
  explicit ScoreQuantiles(std::vector<double> knots);  // ascending
  static ScoreQuantiles of(std::vector<double> scores);

  // Share of known windows scoring below `score`, interpolated between quantiles. Above the
  // largest it keeps growing past 1, by (score - top) / (top - median), so scores far out still
  // rank.
  double share(double score) const;
  // The score below which `share` (in [0, 1]) of known windows fall: share's inverse,
  // interpolated between quantiles. Requires !empty().
  double valueAt(double share) const;
  const std::vector<double>& knots() const { return knots_; }
  bool empty() const { return knots_.empty(); }

 private:
  std::vector<double> knots_;
};

// Class-conditional Gaussians over window signatures, each covariance shrunk towards its mean
// variance (shrinkage in [0, 1]) so few or correlated windows still give a usable density.
class TerrainDensity {
 public:
  // `windows` normalised, labels in [0, classes); classes with fewer than 2 windows are left
  // out. InvalidArgument when no class has 2.
  static absl::StatusOr<TerrainDensity> fit(const WindowBatch& windows, int classes,
                                            double shrinkage = 0.01);

  // Per window: the smallest over classes of 0.5 (Mahalanobis² + log det Σ) — a negative
  // log-likelihood up to a constant [nats]; larger is less like the training terrain.
  std::vector<double> score(const float* windows, int count) const;

  // A plain-text file (dimensions, then per class its mean, log det and Cholesky factor).
  absl::Status save(const std::string& path) const;
  // InvalidArgument naming the file for a malformed one or a different channel count.
  static absl::StatusOr<TerrainDensity> load(const std::string& path, int channels, int samples);

  int channels() const { return channels_; }
  int samples() const { return samples_; }
  int classesKept() const { return static_cast<int>(classes_.size()); }

 private:
  struct ClassGaussian {
    Eigen::VectorXd mean;       // standardised signature space
    Eigen::MatrixXd cholesky;   // lower factor L of the shrunk covariance (what is stored)
    Eigen::MatrixXd whitening;  // L^-1, derived
    double log_det = 0;
  };
  int channels_ = 0, samples_ = 0;
  Eigen::VectorXd feature_mean_, feature_scale_;  // standardisation of the signatures
  std::vector<ClassGaussian> classes_;
};

// Class means and one shared covariance over the network's own features (TerrainClassifier::
// features): a Mahalanobis detector. It sees what the network learnt to use, which the
// signature density does not (measured: it flags Vulpi's DIRT_ROAD, which the signature
// misses, and misses CONCRETE, which the signature flags).
class FeatureDensity {
 public:
  // InvalidArgument when no class has 2 rows or the shapes disagree.
  static absl::StatusOr<FeatureDensity> fit(const FeatureMatrix& features,
                                            const std::vector<std::int32_t>& labels, int classes);
  // Per row: the smallest over classes of 0.5 Mahalanobis² to the class mean.
  std::vector<double> score(const FeatureMatrix& features) const;
  absl::Status save(const std::string& path) const;
  // InvalidArgument naming the file for a malformed one. Its dimensions must be the
  // network's feature count (ModelBundle::load checks them).
  static absl::StatusOr<FeatureDensity> load(const std::string& path);
  int dims() const { return static_cast<int>(cholesky_.rows()); }

 private:
  Eigen::MatrixXd means_;      // [dims, classes kept]
  Eigen::MatrixXd cholesky_;   // lower factor of the shared covariance (what is stored)
  Eigen::MatrixXd whitening_;  // its inverse, derived
};

// A linear model of known terrain's short waveforms: the principal subspace of patches (every
// channel over `patch()` consecutive samples) of training windows, keeping an eighth of the
// patch's dimensions. A window's score is, summed over channels, the log of the share of the
// channel's own variance [normalised units^2] that the subspace leaves unexplained: high where
// the window's waveforms are unlike known terrain's, whatever its amplitude. (A reconstruction
// error normalised by the input's own complexity, after Serra et al. 2020; measured: it flags
// Vulpi's DIRT_ROAD and CONCRETE, each of which one of the two densities misses.)
class WaveformModel {
 public:
  // `windows` normalised. InvalidArgument when there are none or they are shorter than 4
  // samples.
  static absl::StatusOr<WaveformModel> fit(const WindowBatch& windows);
  // Per window [log ratio, summed over channels]; larger is less like the training terrain.
  std::vector<double> score(const float* windows, int count) const;

  // A plain-text file (dimensions, the patch mean, the basis row by row).
  absl::Status save(const std::string& path) const;
  // InvalidArgument naming the file for a malformed one or a different window shape.
  static absl::StatusOr<WaveformModel> load(const std::string& path, int channels, int samples);

  int channels() const { return channels_; }
  int samples() const { return samples_; }
  int patch() const { return patch_; }                                // [samples]
  int components() const { return static_cast<int>(basis_.cols()); }  // subspace dimensions

  // The patch length for windows of this shape: a sixth of the window, at most 512 values
  // over all channels, at least 2 samples.
  static int patchLength(int channels, int samples);

 private:
  // Single-precision copies for score(), made once by fit and load.
  void deriveScoringCopies();

  int channels_ = 0, samples_ = 0, patch_ = 0;
  Eigen::VectorXd mean_;     // [channels * patch], channel-major: value c * patch + t
  Eigen::MatrixXd basis_;    // [channels * patch, components], orthonormal columns
  Eigen::VectorXf mean_f_;   // derived
  Eigen::MatrixXf basis_f_;  // derived
};

// How a model combines its signals' shares into one statistic.
enum class NoveltyCombination {
  // The largest share (Tippett's rule): bundles written before session 23, which read without
  // a `combine` key.
  kLargestShare,
  // Fisher's method: the sum over signals of -log(1 - share), the share's upper tail continued
  // past the validation windows' largest score, so far-out scores keep ranking. Unseen terrain
  // that raises two or three signals somewhat scores above known terrain that raises one
  // (measured, with the waveform's per-class ranks: Vulpi and gravel's OOD AUROC 0.823-0.839
  // against the largest share's 0.776-0.792 over three seeds, README "Novel terrain").
  kFisher,
};

struct NoveltyModel {
  NoveltyCombination combination = NoveltyCombination::kLargestShare;
  ScoreQuantiles entropy;                         // predictive entropy [nats] on validation
  std::optional<TerrainDensity> density;          // none: entropy alone
  ScoreQuantiles density_scores;                  // density scores on validation
  std::optional<FeatureDensity> feature_density;  // none: no network-feature signal
  ScoreQuantiles feature_scores;                  // its scores on validation
  std::optional<WaveformModel> waveform;          // none: no waveform signal (older bundles)
  ScoreQuantiles waveform_scores;                 // its scores on validation
  // Per class, the waveform scores of the validation windows predicted as that class: a window
  // is ranked among those, since rough terrain leaves more of its variance unexplained than
  // smooth terrain does. An empty entry (fewer than kMinClassWindows windows, or none given)
  // falls back on the pooled waveform_scores.
  std::vector<ScoreQuantiles> waveform_class_scores;
  static constexpr int kMinClassWindows = 20;
  double threshold = 1.0;  // combined statistic exceeded by false_alarm of validation
  // The share of validation windows the threshold was set to flag (bundles written before
  // session 27 read 0.05, the only share then). New drives see more flagged, which a smaller
  // share trades against detection (README, "Choosing the novelty flag's operating point").
  double false_alarm = kDefaultFalseAlarm;
  static constexpr double kDefaultFalseAlarm = 0.05;
  // The shares the tools let a user set (train, eval, the server, LoadModel): below 0.1 % the
  // threshold sits past the validation windows' largest score, above 50 % the flag says little.
  static constexpr double kLowestFalseAlarmSetting = 0.001;
  static constexpr double kHighestFalseAlarmSetting = 0.5;
  // The combined statistic's quantiles over the validation windows, so that another share can
  // be set without retraining (setFalseAlarm). Empty for bundles written before session 27.
  ScoreQuantiles statistic_scores;

  // Novelty scores (> 1: novel) of normalised windows and their prediction (and their
  // network features, which a model with a feature density needs).
  Eigen::VectorXf score(const Prediction& prediction, const float* windows, int count,
                        const FeatureMatrix* features = nullptr) const;
  // The same scores into `prediction.novelty_score`, and each signal's own score into
  // `terrain_density_nll` / `feature_density_nll` / `waveform_residual` (left empty for a
  // signal the model lacks), so users can rank the signals themselves.
  void annotate(Prediction& prediction, const float* windows, int count,
                const FeatureMatrix* features = nullptr) const;

  // Fits the densities and the waveform model on `train` (the feature density when the
  // features of both parts are given), the quantile sets and the threshold on `validation` and the
  // classifier's predictive entropy of each of its windows (and its predicted class, for the
  // waveform's per-class quantiles), so that `false_alarm` (in (0, 1)) of the validation windows
  // are flagged. FailedPrecondition for an empty validation set or a count mismatch;
  // InvalidArgument for a share outside (0, 1).
  static absl::StatusOr<NoveltyModel> fit(
      const WindowBatch& train, const WindowBatch& validation,
      const std::vector<double>& validation_entropy_nats, int classes,
      double false_alarm = kDefaultFalseAlarm, const FeatureMatrix* train_features = nullptr,
      const FeatureMatrix* validation_features = nullptr,
      const std::vector<std::int32_t>* validation_predicted = nullptr);
  // Moves the threshold to the statistic that `share` (in (0, 1)) of validation windows exceed,
  // read from statistic_scores (so within one percentile step of what fit() would set).
  // InvalidArgument for a share outside (0, 1); FailedPrecondition for a model without the
  // statistic's quantiles (older bundles: retrain with the share instead).
  absl::Status setFalseAlarm(double share);
  // A model flagging predictive entropy above `threshold_nats` alone (bundles that stored only
  // that): its score is entropy / threshold above the threshold, 0 below.
  static NoveltyModel entropyOnly(double threshold_nats);
  // The entropy threshold [nats] of an entropyOnly model; none otherwise.
  std::optional<double> entropyThresholdNats() const;
};

}  // namespace regolith::classifier
