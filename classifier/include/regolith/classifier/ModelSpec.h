#pragma once
// What network to build: architecture, uncertainty method and hyperparameters. Plain data, no
// LibTorch, so tools (tuning, CLI, bundles) can handle specs without the network library.

#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"

namespace YAML {
class Node;
class Emitter;
}  // namespace YAML

namespace regolith::classifier {

// The network families (paper, Table 1, and the dl-4-tsc baselines). Input is always
// [batch, channels, time] of normalised samples; output K class logits.
//   cnn       1-3 blocks Conv1D -> BatchNorm -> ReLU -> MaxPool, then `head`, then dense
//   lstm      1-3 stacked LSTM layers (units per layer), classified from the last step
//   cnn-lstm  the conv blocks of `cnn`, then the LSTM layers of `lstm`
//   fcn       Conv(128,k8)/(256,k5)/(128,k3) with BN + ReLU, global average pooling, dense
//   resnet    3 residual blocks 64/128/128 (k8 -> k5 -> k3, 1x1-conv shortcut), GAP, dense
//   encoder   Conv(128,k5)/(256,k11)/(512,k21) + instance norm + PReLU + dropout, attention,
//             dense(256, sigmoid) per step, instance norm, flatten, dense
// fcn, resnet and encoder use their sources' fixed widths; filters/kernels/pool are ignored.
inline constexpr const char* kArchitectures[] = {"cnn", "lstm",   "cnn-lstm",
                                                 "fcn", "resnet", "encoder"};

// How a network expresses its uncertainty (placements as in the paper):
//   none         standard layers; dropout (where the architecture has it) only at training
//   mc-dropout   dropout kept on at inference: after the conv of the first two conv blocks and
//                before the classifier when there are LSTM layers (TSC nets: their dropout,
//                and one before the output layer)
//   dropconnect  Bernoulli masks on weights at training and inference: the conv layers of
//                cnn / cnn-lstm / fcn / encoder and resnet's block convs, the dense classifier
//                of lstm, fcn and encoder
//   flipout      mean-field Gaussian output layer (Wen et al. 2018), trained on the ELBO
//                cross-entropy + KL(q || N(0, prior_sigma^2)) / N_train
//   ensemble     `ensemble_members` networks from independent seeds; each member is one pass
//                (member_uq none) or M MC-dropout passes (member_uq mc-dropout)
// cnn's classifier input: "gap" (global average pooling over time: the weights fit any window
// length and rate, and the features do not memorise where in the window an event fell) or
// "flatten" (the paper: every pooled step's features, so the dense layer depends on the window).
inline constexpr const char* kHeads[] = {"gap", "flatten"};
// Where the conv blocks of cnn / cnn-lstm drop units (training, and inference in mc-dropout):
// "block" (after every block's pooling, as in common time-series CNNs: each block's output is
// perturbed, so the passes disagree more where the model is unsure) or "conv" (the paper: after
// the conv of the first two blocks, before BatchNorm).
inline constexpr const char* kDropoutPlacements[] = {"block", "conv"};
// "conv": how many of the first conv blocks drop (the paper's two); every implementation of the
// placement (the modules, the fast path, the native trainer) reads it here.
inline constexpr int kConvDropoutBlocks = 2;

// What the conv blocks of cnn / cnn-lstm read:
//   raw              the normalised samples, [channels, window]
//   spectrogram      per channel, log(1 + |STFT|) of Hann-windowed frames of
//                    `spectrogram_frame` samples every `spectrogram_hop` (no padding), then a
//                    learned batch norm: [channels x (frame / 2 + 1) bins, frames]
//   raw+spectrogram  both, cnn with the gap head only: the conv blocks read the samples, a
//                    second stack (`spectrogram_filters` / `spectrogram_kernels`, no pooling,
//                    dropout as the first) reads the spectrogram, and the head reads both
//                    stacks' time averages, the samples' first.
// The spectrogram sees how vibration spreads its energy over frequency, which a new
// recording's gain and offset move far less than the raw samples; the samples keep what the
// spectrogram's frames smear (impacts, effort levels and their sign).
inline constexpr const char* kFrontEnds[] = {"raw", "spectrogram", "raw+spectrogram"};

// The arithmetic of the fast path's heaviest products at inference (FastInference.h): "fp32",
// or "int16" (the convolutions' and the LSTM's products in 16-bit integers with FP32 scales;
// probabilities within a few 1e-3 of fp32's, 4e-4 at most measured on trained models; faster
// where the vector unit multiplies 16-bit pairs). Training is always FP32.
// "bf16": the direct convolutions' products with BF16 operands and FP32 sums, on CPUs with
// AVX-512 BF16 (else FP32); transformed conv layers and the LSTM stay FP32.
inline constexpr const char* kInferencePrecisions[] = {"fp32", "int16", "bf16"};

inline constexpr const char* kUqMethods[] = {"none", "mc-dropout", "dropconnect", "flipout",
                                             "ensemble"};

// The defaults are the ones `regolith train` uses, chosen by scripts/defaults_study.py across
// datasets and settings (README, "Choosing the defaults"): a deep ensemble of 3 MC-dropout
// CNNs. Where one network must do (the fleet's per-window budget, BOHB's runs), set uq_method
// to "mc-dropout": the same network alone.
struct ModelSpec {
  std::string architecture = "cnn";
  std::string uq_method = "ensemble";
  std::vector<int> filters = {32, 32};              // conv filters per block (cnn, cnn-lstm)
  std::vector<int> kernels = {7, 7};                // conv kernel per block [samples]
  int pool = 4;                                     // max-pool size and stride
  std::string head = "gap";                         // cnn only; see kHeads
  std::string dropout_at = "block";                 // cnn, cnn-lstm; see kDropoutPlacements
  std::string front_end = "raw";                    // cnn, cnn-lstm; see kFrontEnds
  int spectrogram_frame = 32;                       // STFT frame length [samples]
  int spectrogram_hop = 8;                          // STFT frame step [samples]
  std::vector<int> spectrogram_filters = {64, 64};  // raw+spectrogram's second stack
  std::vector<int> spectrogram_kernels = {3, 3};    // [frames]
  std::vector<int> lstm_units = {32};               // per LSTM layer (lstm, cnn-lstm)
  float dropout = 0.3f;                             // MC dropout and DropConnect drop probability
  int mc_samples = 10;                              // M stochastic passes at inference
  int ensemble_members = 3;                         // E (ensemble only)
  // Ensemble members' own method: "none" (one pass each) or "mc-dropout" (M passes each, E x M
  // in all: the deep-ensemble and MC-dropout uncertainties combined).
  std::string member_uq = "mc-dropout";
  // Ensembles only (other methods ignore it): each member's front end (kFrontEnds), one per
  // member; empty: every member reads `front_end`. Members of different front ends err
  // differently (README, "Choosing the defaults": three raw members and a raw+spectrogram one
  // are more accurate on Vulpi, a tie over the protocol). The spectrogram settings above serve
  // every member that reads a spectrogram.
  std::vector<std::string> member_front_ends;
  float prior_sigma = 1.0f;  // Flipout prior N(0, sigma^2) on the output weights
  // Softmax temperature applied to every pass's logits; fitted on validation data by train()
  // when TrainOptions::fit_temperature, else 1.
  float temperature = 1.0f;
  std::string inference_precision = "fp32";  // see kInferencePrecisions
};

// InvalidArgument naming the field when the spec cannot be built for this input shape.
absl::Status validateModelSpec(const ModelSpec& spec, int channels, int window_samples,
                               int classes);

// Multiply-adds of one deterministic forward pass for one window, counted over convolutions,
// LSTM gates and dense layers (x2 = FLOPs); for an ensemble whose members differ, the mean over
// its members. Used for GFLOP/s figures.
double multiplyAddsPerPass(const ModelSpec& spec, int channels, int window_samples, int classes);

// YAML form (the bundle's `model:` map). Reading names the missing or malformed key; keys absent
// from older files take the defaults above, except `head` and `dropout_at`, which take the
// paper's "flatten" and "conv" that every bundle before them used, `front_end`, "raw", and
// `ensemble_members` / `member_uq`, 5 and "none", the defaults before session 14, and
// `member_front_ends`, none (every member reads `front_end`).
void writeModelSpec(YAML::Emitter& out, const ModelSpec& spec);
absl::StatusOr<ModelSpec> readModelSpec(const YAML::Node& node, const std::string& file);

// The spectrogram front end's output: bins per channel and frames per window.
struct SpectrogramShape {
  int bins = 0, frames = 0;
};
SpectrogramShape spectrogramShape(const ModelSpec& spec, int window_samples);

// The network of ensemble member `member` (in [0, ensemble_members)) as a spec of its own: the
// members' method (member_uq) and that member's front end. Other specs are returned unchanged.
ModelSpec memberSpec(const ModelSpec& spec, int member);
// Whether any member reads a spectrogram (so its frame and hop matter).
bool readsSpectrogram(const ModelSpec& spec);

bool isStochastic(const ModelSpec& spec);
// Passes per prediction: E (or E x M with MC-dropout members) for ensembles, M for the other
// stochastic modes, else 1.
int passesPerPrediction(const ModelSpec& spec);

}  // namespace regolith::classifier
