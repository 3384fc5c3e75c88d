// The only translation unit of the classifier that includes LibTorch (~40 s to compile): every
// architecture, every uncertainty layer, training and batched inference.
#include <ATen/CPUGeneratorImpl.h>
#include <dlfcn.h>
#include <torch/torch.h>

#include <algorithm>
#include <chrono>
#include <cmath>
#include <deque>
#include <mutex>
#include <optional>
#include <thread>

#include "NativeTrainer.h"
#include "absl/strings/str_cat.h"
#include "regolith/classifier/ChannelLevels.h"
#include "regolith/classifier/FastInference.h"
#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {
namespace {

namespace F = torch::nn::functional;
using torch::Tensor;

// Windows per forward chunk at inference, so M x N copies stay small in memory.
constexpr int kInferenceChunk = 256;
// Flipout posterior scale starts small, sigma = softplus(-6) ~ 2.5e-3, so early training is
// close to the deterministic network.
constexpr double kFlipoutInitialRho = -6.0;

// Weight initialisation uses LibTorch's global generator; one network is built at a time so
// concurrent trainings (tuning workers) each get their seed's weights.
std::mutex& initMutex() {
  static std::mutex m;
  return m;
}

// Per-forward randomness. Rows of the batch are pass-major: row = pass * n + window, so layers
// that need one weight sample per pass (DropConnect, Flipout) can group rows by pass.
struct Noise {
  int passes = 1;
  bool training = false;
  bool sampling = false;  // stochastic inference: uncertainty layers stay random
  at::Generator* generator = nullptr;
  bool uncertaintyActive() const { return training || sampling; }
};

// Inverted dropout with the network's own generator (torch::dropout uses the global one).
Tensor dropout(const Tensor& x, double p, bool active, const Noise& noise) {
  if (!active || p <= 0) return x;
  auto keep = torch::empty_like(x).bernoulli_(1.0 - p, *noise.generator);
  return x * keep / (1.0 - p);
}

Tensor maxPool(const Tensor& x, int pool) {
  return (pool > 1 && x.size(2) >= pool) ? torch::max_pool1d(x, pool) : x;
}

// Conv1d with "same" padding (left (k-1)/2, as Keras and dl-4-tsc) and optional DropConnect:
// one Bernoulli weight mask per pass, all passes in one grouped convolution.
struct StochasticConv1dImpl : torch::nn::Module {
  StochasticConv1dImpl(int in, int out, int kernel, double drop_connect)
      : in(in), out(out), kernel(kernel), drop_connect(drop_connect) {
    weight = register_parameter("weight", torch::empty({out, in, kernel}));
    bias = register_parameter("bias", torch::empty({out}));
    torch::NoGradGuard no_grad;
    torch::nn::init::kaiming_uniform_(weight, std::sqrt(5.0));  // as torch::nn::Conv1d
    const double bound = 1.0 / std::sqrt(static_cast<double>(in * kernel));
    bias.uniform_(-bound, bound);
  }

  Tensor forward(Tensor x, const Noise& noise) {
    const int left = (kernel - 1) / 2;
    if (kernel > 1) x = F::pad(x, F::PadFuncOptions({left, kernel - 1 - left}));
    if (drop_connect <= 0 || !noise.uncertaintyActive()) return torch::conv1d(x, weight, bias);
    const int64_t passes = noise.passes, rows = x.size(0), n = rows / passes, length = x.size(2);
    const auto keep =
        torch::empty({passes, out, in, kernel}).bernoulli_(1.0 - drop_connect, *noise.generator);
    const auto w =
        (weight.unsqueeze(0) * keep / (1.0 - drop_connect)).reshape({passes * out, in, kernel});
    const auto grouped =
        x.view({passes, n, in, length}).transpose(0, 1).reshape({n, passes * in, length});
    const auto y =
        F::conv1d(grouped, w, F::Conv1dFuncOptions().bias(bias.repeat({passes})).groups(passes));
    return y.view({n, passes, out, y.size(2)}).transpose(0, 1).reshape({rows, out, y.size(2)});
  }

  int in, out, kernel;
  double drop_connect;
  Tensor weight, bias;
};
TORCH_MODULE(StochasticConv1d);

enum class DenseKind { kStandard, kDropConnect, kFlipout };

// Dense layer: standard, DropConnect (one mask per pass) or Flipout (Wen et al. 2018): weights
// W = mu + sigma * eps, sigma = softplus(rho), eps ~ N(0, 1) drawn once per pass and decorrelated
// across the windows of a pass by random sign vectors s (inputs) and r (outputs):
// y = x mu^T + b + ((x * s) dW^T) * r. The bias is a point estimate.
struct StochasticLinearImpl : torch::nn::Module {
  StochasticLinearImpl(int in, int out, DenseKind kind, double drop_connect, double prior_sigma)
      : in(in), out(out), kind(kind), drop_connect(drop_connect), prior_sigma(prior_sigma) {
    weight = register_parameter("weight", torch::empty({out, in}));
    bias = register_parameter("bias", torch::empty({out}));
    torch::NoGradGuard no_grad;
    torch::nn::init::kaiming_uniform_(weight, std::sqrt(5.0));  // as torch::nn::Linear
    const double bound = 1.0 / std::sqrt(static_cast<double>(in));
    bias.uniform_(-bound, bound);
    if (kind == DenseKind::kFlipout) {
      rho = register_parameter("rho", torch::full({out, in}, kFlipoutInitialRho));
    }
  }

  Tensor forward(const Tensor& x, const Noise& noise) {
    const auto mean = F::linear(x, weight, bias);
    if (kind == DenseKind::kStandard || !noise.uncertaintyActive()) return mean;
    const int64_t passes = noise.passes, rows = x.size(0), n = rows / passes;
    if (kind == DenseKind::kDropConnect) {
      if (drop_connect <= 0) return mean;
      const auto keep =
          torch::empty({passes, out, in}).bernoulli_(1.0 - drop_connect, *noise.generator);
      const auto w = weight.unsqueeze(0) * keep / (1.0 - drop_connect);
      return (torch::bmm(x.view({passes, n, in}), w.transpose(1, 2)) + bias).view({rows, out});
    }
    const auto sign = [&](int64_t cols) {
      return torch::empty({rows, cols}).bernoulli_(0.5, *noise.generator) * 2.0 - 1.0;
    };
    const auto delta =
        F::softplus(rho) * torch::randn({passes, out, in}, *noise.generator, torch::kFloat32);
    const auto perturbation =
        torch::bmm((x * sign(in)).view({passes, n, in}), delta.transpose(1, 2)).view({rows, out});
    return mean + perturbation * sign(out);
  }

  // KL(q(W) || N(0, prior_sigma^2)) summed over the weights; 0 unless Flipout.
  Tensor kl() const {
    if (kind != DenseKind::kFlipout) return torch::zeros({});
    const auto sigma = F::softplus(rho);
    return (std::log(prior_sigma) - torch::log(sigma) +
            (sigma.square() + weight.square()) / (2.0 * prior_sigma * prior_sigma) - 0.5)
        .sum();
  }

  int in, out;
  DenseKind kind;
  double drop_connect, prior_sigma;
  Tensor weight, bias, rho;
};
TORCH_MODULE(StochasticLinear);

// One member network of any architecture. The trunk produces features; `head` maps them to
// logits and is the Flipout / DropConnect output layer where the spec says so.
// An ensemble's member is built from its own spec (memberSpec).
struct TerrainNetImpl : torch::nn::Module {
  TerrainNetImpl(const ModelSpec& spec, int channels, int window, int classes)
      : arch(spec.architecture),
        mc_dropout(spec.uq_method == "mc-dropout"),
        uses_dropout(spec.uq_method == "none" || spec.uq_method == "mc-dropout"),
        p(spec.dropout),
        pool(spec.pool),
        drop_after_block(spec.dropout_at == "block"),
        average_pool(spec.head == "gap"),
        spectrogram_frame(spec.front_end != "raw" ? spec.spectrogram_frame : 0),
        spectrogram_hop(spec.spectrogram_hop),
        both_stacks(spec.front_end == "raw+spectrogram") {
    const bool dc = spec.uq_method == "dropconnect";
    const double conv_dc = dc && arch != "lstm" ? p : 0.0;
    // Registration order is the weights' order in weights.pt: keep it.
    int width = channels;
    const int spectrogram_width = spectrogram_frame > 0 ? addSpectrogram(spec, channels) : 0;
    if (spectrogram_frame > 0 && !both_stacks) width = spectrogram_width;
    if (arch == "cnn" || arch == "cnn-lstm") width = addConvStack(spec, width, conv_dc);
    if (both_stacks) addSpectrogramStack(spec, spectrogram_width, conv_dc);
    if (arch == "lstm" || arch == "cnn-lstm") width = addLstms(spec, width);
    if (arch == "fcn") width = addFcn(width, conv_dc);
    if (arch == "resnet") width = addResnet(width, conv_dc);
    if (arch == "encoder") width = addEncoder(width, conv_dc);
    int features = width;
    if (arch == "cnn" || arch == "encoder") {
      // Flattened trunk: its size depends on the window; measure it with a dry run.
      torch::NoGradGuard no_grad;
      eval();
      at::Generator g = at::detail::createCPUGenerator(0);
      Noise dry;
      dry.generator = &g;
      features = static_cast<int>(trunk(torch::zeros({1, channels, window}), dry).size(1));
      train();
    }
    const bool dense_dc = dc && (arch == "lstm" || arch == "fcn" || arch == "encoder");
    const DenseKind kind = spec.uq_method == "flipout" ? DenseKind::kFlipout
                           : dense_dc                  ? DenseKind::kDropConnect
                                                       : DenseKind::kStandard;
    head = register_module("head", StochasticLinear(features, classes, kind, p, spec.prior_sigma));
    feature_count = features;
  }

  StochasticConv1d convLayer(const std::string& name, int in, int out, int k, double drop) {
    return register_module(name, StochasticConv1d(in, out, k, drop));
  }
  torch::nn::BatchNorm1d batchNorm(const std::string& name, int width) {
    return register_module(name, torch::nn::BatchNorm1d(width));
  }

  // The spectrogram front end's learned normalisation, one per (channel, bin). Returns the
  // width the conv blocks read.
  int addSpectrogram(const ModelSpec& spec, int channels) {
    const int width = channels * spectrogramShape(spec, 0).bins;
    spectrogram_norm = batchNorm("spec_bn", width);
    hann = torch::hann_window(spectrogram_frame, torch::TensorOptions().dtype(torch::kFloat32));
    return width;
  }

  // raw+spectrogram's second stack, over the spectrogram's frames (no pooling).
  void addSpectrogramStack(const ModelSpec& spec, int width, double conv_dc) {
    for (std::size_t b = 0; b < spec.spectrogram_filters.size(); ++b) {
      spectrogram_convs.push_back(convLayer(absl::StrCat("spec_conv", b), width,
                                            spec.spectrogram_filters[b],
                                            spec.spectrogram_kernels[b], conv_dc));
      spectrogram_norms.push_back(
          batchNorm(absl::StrCat("spec_conv_bn", b), spec.spectrogram_filters[b]));
      width = spec.spectrogram_filters[b];
    }
  }

  // [rows, channels, time] -> [rows, channels x bins, frames]: log(1 + |STFT|), channel-major.
  Tensor spectrogram(const Tensor& x) {
    const auto rows = x.size(0), channels = x.size(1);
    const Tensor z = torch::stft(x.reshape({rows * channels, x.size(2)}), spectrogram_frame,
                                 spectrogram_hop, spectrogram_frame, hann, /*center=*/false,
                                 "constant", /*normalized=*/false, /*onesided=*/true,
                                 /*return_complex=*/true);
    const Tensor magnitude = torch::log1p(torch::abs(z));  // [rows x channels, bins, frames]
    return spectrogram_norm->forward(
        magnitude.reshape({rows, channels * magnitude.size(1), magnitude.size(2)}));
  }

  // The paper's CNN trunk: conv + batch norm per block. Returns the output width.
  int addConvStack(const ModelSpec& spec, int width, double conv_dc) {
    for (std::size_t b = 0; b < spec.filters.size(); ++b) {
      convs.push_back(
          convLayer(absl::StrCat("conv", b), width, spec.filters[b], spec.kernels[b], conv_dc));
      norms.push_back(batchNorm(absl::StrCat("bn", b), spec.filters[b]));
      width = spec.filters[b];
    }
    return width;
  }

  int addLstms(const ModelSpec& spec, int width) {
    for (std::size_t l = 0; l < spec.lstm_units.size(); ++l) {
      lstms.push_back(register_module(
          absl::StrCat("lstm", l),
          torch::nn::LSTM(torch::nn::LSTMOptions(width, spec.lstm_units[l]).batch_first(true))));
      width = spec.lstm_units[l];
    }
    return width;
  }

  // Wang et al.'s FCN: 128/256/128 filters, kernels 8/5/3.
  int addFcn(int width, double conv_dc) {
    const int widths[] = {128, 256, 128}, kernels[] = {8, 5, 3};
    for (int b = 0; b < 3; ++b) {
      convs.push_back(convLayer(absl::StrCat("conv", b), width, widths[b], kernels[b], conv_dc));
      norms.push_back(batchNorm(absl::StrCat("bn", b), widths[b]));
      width = widths[b];
    }
    return width;
  }

  // Three residual blocks of three convs (64/128/128 filters, kernels 8/5/3).
  int addResnet(int width, double conv_dc) {
    const int kernels[] = {8, 5, 3};
    int block = 0;
    for (int out : {64, 128, 128}) {
      for (int j = 0; j < 3; ++j) {
        const auto name = absl::StrCat("block", block, "_conv", j);
        convs.push_back(convLayer(name, j == 0 ? width : out, out, kernels[j], conv_dc));
        norms.push_back(batchNorm(absl::StrCat("block", block, "_bn", j), out));
      }
      // Shortcut: 1x1 conv + BN when widths differ, BN alone when they match; never dropped.
      shortcuts.push_back(
          out != width ? convLayer(absl::StrCat("block", block, "_shortcut"), width, out, 1, 0)
                       : StochasticConv1d(nullptr));
      shortcut_norms.push_back(batchNorm(absl::StrCat("block", block, "_shortcut_bn"), out));
      width = out;
      ++block;
    }
    return width;
  }

  // Serrà et al.'s encoder: conv + instance norm + PReLU blocks, then attention.
  int addEncoder(int width, double conv_dc) {
    const int widths[] = {128, 256, 512}, kernels[] = {5, 11, 21};
    for (int b = 0; b < 3; ++b) {
      convs.push_back(convLayer(absl::StrCat("conv", b), width, widths[b], kernels[b], conv_dc));
      instance_norms.push_back(register_module(
          absl::StrCat("in", b),
          torch::nn::InstanceNorm1d(torch::nn::InstanceNorm1dOptions(widths[b]).affine(true))));
      prelus.push_back(
          register_module(absl::StrCat("prelu", b),
                          torch::nn::PReLU(torch::nn::PReLUOptions().num_parameters(widths[b]))));
      width = widths[b];
    }
    attention_dense = convLayer("attention_dense", 256, 256, 1, conv_dc);
    instance_norms.push_back(register_module(
        "in_attention",
        torch::nn::InstanceNorm1d(torch::nn::InstanceNorm1dOptions(256).affine(true))));
    return width;
  }

  // Dropout layers: regularisation at training in `none` mode, kept at inference in mc-dropout.
  bool dropoutActive(const Noise& n) const {
    return uses_dropout && (n.training || (mc_dropout && n.sampling));
  }

  // The conv blocks, on the samples or (front end "spectrogram") on the spectrogram.
  Tensor convBlocks(const Tensor& x, const Noise& n) {
    const bool on_spectrogram = spectrogram_frame > 0 && !both_stacks;
    return blocks(on_spectrogram ? spectrogram(x) : x, convs, norms, pool, n);
  }

  Tensor blocks(Tensor x, std::vector<StochasticConv1d>& stack_convs,
                std::vector<torch::nn::BatchNorm1d>& stack_norms, int stack_pool, const Noise& n) {
    for (std::size_t b = 0; b < stack_convs.size(); ++b) {
      x = stack_convs[b]->forward(x, n);
      if (!drop_after_block && static_cast<int>(b) < kConvDropoutBlocks) {
        x = dropout(x, p, dropoutActive(n), n);
      }
      x = maxPool(torch::relu(stack_norms[b]->forward(x)), stack_pool);
      if (drop_after_block) x = dropout(x, p, dropoutActive(n), n);
    }
    return x;
  }

  // cnn's features: the time average ("gap") or flatten of the conv blocks; with both stacks,
  // the samples' average, then the spectrogram's.
  Tensor cnnFeatures(const Tensor& x, const Noise& n) {
    if (!average_pool) return convBlocks(x, n).flatten(1);
    if (!both_stacks) return convBlocks(x, n).mean(2);
    const Tensor raw = convBlocks(x, n).mean(2);
    const Tensor frequency =
        blocks(spectrogram(x), spectrogram_convs, spectrogram_norms, 1, n).mean(2);
    return torch::cat({raw, frequency}, 1);
  }

  Tensor lstmLastStep(Tensor x) {
    x = x.transpose(1, 2);  // [rows, time, features]
    for (auto& l : lstms) x = std::get<0>(l->forward(x));
    return x.select(1, x.size(1) - 1);
  }

  Tensor trunk(Tensor x, const Noise& n) {
    if (arch == "cnn") return cnnFeatures(x, n);
    if (arch == "lstm") return dropout(lstmLastStep(x), p, dropoutActive(n), n);
    if (arch == "cnn-lstm") return dropout(lstmLastStep(convBlocks(x, n)), p, dropoutActive(n), n);
    if (arch == "fcn") {
      for (std::size_t b = 0; b < convs.size(); ++b) {
        x = torch::relu(norms[b]->forward(convs[b]->forward(x, n)));
      }
      return dropout(x.mean(2), p, dropoutActive(n), n);
    }
    if (arch == "resnet") {
      for (std::size_t block = 0; block < shortcuts.size(); ++block) {
        Tensor y = x;
        for (int j = 0; j < 3; ++j) {
          y = norms[block * 3 + j]->forward(convs[block * 3 + j]->forward(y, n));
          if (j < 2) y = torch::relu(y);
        }
        const Tensor s = shortcuts[block] ? shortcuts[block]->forward(x, n) : x;
        x = torch::relu(y + shortcut_norms[block]->forward(s));
      }
      return dropout(x.mean(2), p, dropoutActive(n), n);
    }
    // encoder
    for (std::size_t b = 0; b < convs.size(); ++b) {
      x = prelus[b]->forward(instance_norms[b]->forward(convs[b]->forward(x, n)));
      x = dropout(x, p, dropoutActive(n), n);
      if (b < 2) x = maxPool(x, 2);
    }
    const auto half = x.size(1) / 2;
    x = x.slice(1, 0, half) * torch::softmax(x.slice(1, half, x.size(1)), 1);
    x = torch::sigmoid(attention_dense->forward(x, n));
    return instance_norms.back()->forward(x).flatten(1);
  }

  Tensor forward(const Tensor& x, const Noise& n) { return head->forward(trunk(x, n), n); }
  Tensor kl() const { return head->kl(); }

  std::string arch;
  int feature_count = 0;  // what the head reads
  bool mc_dropout, uses_dropout;
  double p;
  int pool;
  bool drop_after_block, average_pool;
  int spectrogram_frame, spectrogram_hop;  // frame 0: raw samples
  bool both_stacks;                        // raw+spectrogram
  torch::nn::BatchNorm1d spectrogram_norm{nullptr};
  std::vector<StochasticConv1d> spectrogram_convs;
  std::vector<torch::nn::BatchNorm1d> spectrogram_norms;
  Tensor hann;  // the STFT's periodic Hann window
  std::vector<StochasticConv1d> convs, shortcuts;
  std::vector<torch::nn::BatchNorm1d> norms, shortcut_norms;
  std::vector<torch::nn::LSTM> lstms;
  std::vector<torch::nn::InstanceNorm1d> instance_norms;
  std::vector<torch::nn::PReLU> prelus;
  StochasticConv1d attention_dense{nullptr};
  StochasticLinear head{nullptr};
};
TORCH_MODULE(TerrainNet);

// All members under one module, so weights save and load as one archive.
struct MembersImpl : torch::nn::Module {
  MembersImpl(const ModelSpec& spec, int channels, int window, int classes, std::uint64_t seed) {
    const int count = spec.uq_method == "ensemble" ? spec.ensemble_members : 1;
    std::lock_guard lock(initMutex());
    for (int e = 0; e < count; ++e) {
      torch::manual_seed(seed + static_cast<std::uint64_t>(e) * 7919);
      nets.push_back(register_module(absl::StrCat("member", e),
                                     TerrainNet(memberSpec(spec, e), channels, window, classes)));
    }
  }
  std::vector<TerrainNet> nets;
};
TORCH_MODULE(Members);

Tensor asTensor(const float* data, int count, int channels, int window) {
  // from_blob does not own or copy; the caller keeps `data` alive during use.
  return torch::from_blob(const_cast<float*>(data), {count, channels, window}, torch::kFloat32);
}

absl::Status checkShape(const WindowBatch& b, int channels, int window) {
  if (b.count > 0 && (b.channels != channels || b.window != window)) {
    return absl::InvalidArgumentError(absl::StrCat("batch shape [", b.channels, ", ", b.window,
                                                   "] does not match the network's [", channels,
                                                   ", ", window, "]"));
  }
  return absl::OkStatus();
}

// Mean NLL of the pass-averaged, tempered softmax; logits [passes, rows, K]. In log space
// (log-mean-exp over the passes) so that a confident error costs what it should: a floor on the
// probability would cap that cost and let the search sharpen past the evidence.
double temperedNll(const Tensor& logits, const Tensor& labels, double temperature) {
  const auto log_p = torch::logsumexp(torch::log_softmax(logits / temperature, 2), 0) -
                     std::log(static_cast<double>(logits.size(0)));
  return -log_p.gather(1, labels.unsqueeze(1)).mean().item<double>();
}

NamedTensors exportWeights(TerrainNet& net) {
  NamedTensors out;
  const auto add = [&](const std::string& name, const Tensor& t) {
    const auto c = t.detach().to(torch::kFloat32).contiguous();
    NamedTensor n;
    n.shape = c.sizes().vec();
    n.values.assign(c.data_ptr<float>(), c.data_ptr<float>() + c.numel());
    out[name] = std::move(n);
  };
  for (const auto& p : net->named_parameters()) add(p.key(), p.value());
  for (const auto& b : net->named_buffers()) add(b.key(), b.value());
  return out;
}

// Whether options.trainer has a member of this spec train natively ("native" on a spec it
// cannot train is refused when its trainer is made).
bool trainsNatively(const ModelSpec& member_spec, const TrainOptions& options) {
  return options.trainer == "native" ||
         (options.trainer == "auto" && NativeTrainer::supports(member_spec));
}

template <std::size_t N>
bool oneOf(const std::string& value, const char* const (&names)[N]) {
  return std::find(std::begin(names), std::end(names), value) != std::end(names);
}

// A network's FP32 parameters and buffers as the native trainer updates them: in place.
LiveTensors liveTensors(TerrainNet& net) {
  LiveTensors out;
  const auto add = [&](const std::string& name, const Tensor& t) {
    if (t.scalar_type() == torch::kFloat32 && t.is_contiguous())
      out[name] = {t.data_ptr<float>(), t.sizes().vec()};
  };
  for (const auto& p : net->named_parameters()) add(p.key(), p.value());
  for (const auto& b : net->named_buffers()) add(b.key(), b.value());
  return out;
}

class TailAverage;  // below: the mean of a network's last epochs' weights

}  // namespace

struct TerrainClassifier::Impl {
  ModelSpec spec;
  int channels, window, classes;
  mutable Members members{nullptr};
  mutable at::Generator generator = at::detail::createCPUGenerator(1);
  // Inference flips train/eval state of the modules: one call at a time per classifier.
  mutable std::mutex mutex;
  // One per member (ensembles: each member's passes run on its own network); empty where the
  // fast path has no form for the spec.
  std::vector<FastNetwork> fast;
  // Member 0 without dropout: the novelty model's features (the head's input of that member).
  std::optional<FastNetwork> fast_features;
  bool use_fast = true;
  mutable std::uint64_t fast_rng = 1;

  // Training (TerrainClassifier::train), step by step.
  struct TrainingSet;
  TrainingSet trainingSet(const WindowBatch& train, const WindowBatch& validation,
                          const TrainOptions& options) const;
  Tensor scaledSpread(const std::vector<double>& spread, double scale) const;  // [1, C, 1]
  double trainEpoch(TerrainNet& net, torch::optim::Adam& optimizer, NativeTrainer* native,
                    const TrainingSet& t, const TrainOptions& options, Noise& noise,
                    double& windows_seen);
  absl::StatusOr<std::optional<NativeTrainer>> nativeTrainer(std::size_t member,
                                                             const TrainingSet& t,
                                                             const TrainOptions& options);
  void validate(TerrainNet& net, const TrainingSet& t, Noise& noise, EpochReport& er) const;
  absl::Status trainMember(std::size_t member, const TrainingSet& t, const TrainOptions& options,
                           const EpochCallback& on_epoch, TrainReport& report,
                           double& windows_seen);
  void averageTail(TerrainNet& net, const TailAverage& tail, const TrainingSet& t, Noise& noise,
                   TrainReport& report) const;
  absl::Status trainMembers(const TrainingSet& t, const TrainOptions& options,
                            const EpochCallback& on_epoch, TrainReport& report,
                            double& windows_seen);
  void fitTemperature(const TrainingSet& t, const TrainOptions& options, TrainReport& report);

  // Re-exports the weights after they change (creation, loading, training).
  absl::Status refreshFast() {
    fast.clear();
    fast_features.reset();
    // An ensemble member is a network of the members' own method and its own front end.
    const int count = static_cast<int>(members->nets.size());
    for (int e = 0; e < count; ++e)
      if (!FastNetwork::supports(memberSpec(spec, e))) return absl::OkStatus();
    FastOptions options;
    if (spec.inference_precision == "int16") options.precision = InferencePrecision::kInt16;
    if (spec.inference_precision == "bf16") options.precision = InferencePrecision::kBf16;
    std::vector<FastNetwork> built;
    std::optional<FastNetwork> features;
    for (int e = 0; e < count; ++e) {
      const ModelSpec member = memberSpec(spec, e);
      const NamedTensors weights = exportWeights(members->nets[static_cast<std::size_t>(e)]);
      if (!features) {  // member 0 without dropout, in FP32 like the modules' features
        ModelSpec deterministic = member;
        deterministic.uq_method = "none";
        auto f = FastNetwork::create(deterministic, channels, window, classes, weights);
        if (!f.ok()) return f.status();
        features.emplace(std::move(*f));
      }
      auto f = FastNetwork::create(member, channels, window, classes, weights, options);
      if (!f.ok()) return f.status();
      built.push_back(std::move(*f));
    }
    fast = std::move(built);
    fast_features = std::move(features);
    return absl::OkStatus();
  }
  bool fastReady() const { return use_fast && !fast.empty(); }

  // Logits of all passes for n windows: [passes, n, K]. Ensembles: one pass per member.
  Tensor passLogits(const Tensor& x, int passes, bool sampling) const {
    Noise noise;
    noise.generator = &generator;
    noise.sampling = sampling;
    const auto n = x.size(0);
    if (spec.uq_method == "ensemble") {
      // Each member: one pass, or M MC-dropout passes in one batch; [E * M, n, K] in all.
      const bool member_mc = spec.member_uq == "mc-dropout" && sampling;
      noise.passes = member_mc ? std::max(1, passes / spec.ensemble_members) : 1;
      noise.sampling = member_mc;
      std::vector<Tensor> out;
      for (auto& net : members->nets) {
        const auto rows = noise.passes == 1 ? x : x.repeat({noise.passes, 1, 1});
        out.push_back(net->forward(rows, noise).view({noise.passes, n, classes}));
      }
      return torch::cat(out, 0);
    }
    noise.passes = sampling ? passes : 1;
    const auto rows = noise.passes == 1 ? x : x.repeat({noise.passes, 1, 1});
    return members->nets[0]->forward(rows, noise).view({noise.passes, n, classes});
  }
};

bool bf16TrainingSupported() { return NativeTrainer::bf16Supported(); }

int libTorchThreads() { return torch::get_num_threads(); }

void setLibTorchThreads(int threads) {
  if (threads <= 0) return;
  torch::set_num_threads(threads);
  // The BLAS under LibTorch keeps a pool of its own, whose idle workers spin; Debian's OpenBLAS
  // (when it is the BLAS in use) is told too. Looked up at run time: no link to a given BLAS.
  using SetThreads = void (*)(int);
  if (auto set = reinterpret_cast<SetThreads>(dlsym(RTLD_DEFAULT, "openblas_set_num_threads"))) {
    set(threads);
  }
}

TerrainClassifier::TerrainClassifier(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
TerrainClassifier::TerrainClassifier(TerrainClassifier&&) noexcept = default;
TerrainClassifier& TerrainClassifier::operator=(TerrainClassifier&&) noexcept = default;
TerrainClassifier::~TerrainClassifier() = default;

absl::StatusOr<TerrainClassifier> TerrainClassifier::create(const ModelSpec& spec, int channels,
                                                            int window_samples, int classes,
                                                            std::uint64_t seed) {
  if (auto s = validateModelSpec(spec, channels, window_samples, classes); !s.ok()) return s;
  auto impl = std::make_unique<Impl>();
  impl->spec = spec;
  impl->channels = channels;
  impl->window = window_samples;
  impl->classes = classes;
  impl->generator.set_current_seed(seed);
  try {
    impl->members = Members(spec, channels, window_samples, classes, seed);
    impl->members->eval();
    impl->fast_rng = seed;
    if (auto s = impl->refreshFast(); !s.ok()) return absl::InternalError(s.message());
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(
        absl::StrCat("cannot build network: ", e.what_without_backtrace()));
  }
  return TerrainClassifier(std::move(impl));
}

absl::StatusOr<TerrainClassifier> TerrainClassifier::load(const std::string& weights_path,
                                                          const ModelSpec& spec, int channels,
                                                          int window_samples, int classes) {
  auto created = create(spec, channels, window_samples, classes, 0);
  if (!created.ok()) return created.status();
  try {
    torch::serialize::InputArchive archive;
    archive.load_from(weights_path);
    created->impl_->members->load(archive);
  } catch (const c10::Error& e) {
    return absl::InvalidArgumentError(absl::StrCat(
        weights_path, ": weights do not match the bundle's model: ", e.what_without_backtrace()));
  }
  created->impl_->members->eval();
  if (auto s = created->impl_->refreshFast(); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat(weights_path, ": ", s.message()));
  }
  return created;
}

absl::Status TerrainClassifier::save(const std::string& weights_path) const {
  std::lock_guard lock(impl_->mutex);
  try {
    torch::serialize::OutputArchive archive;
    impl_->members->save(archive);
    archive.save_to(weights_path);
  } catch (const c10::Error& e) {
    return absl::DataLossError(absl::StrCat(weights_path, ": ", e.what_without_backtrace()));
  }
  return absl::OkStatus();
}

void TerrainClassifier::seedInference(std::uint64_t seed) const {
  std::lock_guard lock(impl_->mutex);
  impl_->generator.set_current_seed(seed);
  impl_->fast_rng = seed;
}

void TerrainClassifier::setFastInference(bool enabled) {
  std::lock_guard lock(impl_->mutex);
  impl_->use_fast = enabled;
}

absl::Status TerrainClassifier::setTemperature(float temperature) {
  if (!(temperature > 0) || !std::isfinite(temperature)) {
    return absl::InvalidArgumentError(absl::StrCat("temperature must be > 0, got ", temperature));
  }
  std::lock_guard lock(impl_->mutex);
  impl_->spec.temperature = temperature;
  if (auto s = impl_->refreshFast(); !s.ok()) return absl::InternalError(s.message());
  return absl::OkStatus();
}

bool TerrainClassifier::usesFastInference() const {
  std::lock_guard lock(impl_->mutex);
  return impl_->fastReady();
}

absl::Status TerrainClassifier::setInferencePrecision(const std::string& precision) {
  std::lock_guard lock(impl_->mutex);
  ModelSpec changed = impl_->spec;
  changed.inference_precision = precision;
  if (auto s = validateModelSpec(changed, impl_->channels, impl_->window, impl_->classes);
      !s.ok()) {
    return s;
  }
  impl_->spec = changed;
  if (auto s = impl_->refreshFast(); !s.ok()) return absl::InternalError(s.message());
  return absl::OkStatus();
}

std::string TerrainClassifier::inferencePrecision() const {
  std::lock_guard lock(impl_->mutex);
  if (!impl_->fastReady()) return "fp32";
  switch (impl_->fast.front().precision()) {
    case InferencePrecision::kInt16:
      return "int16";
    case InferencePrecision::kBf16:
      return "bf16";
    default:
      return "fp32";
  }
}

namespace {

// The learning rate of `epoch` (1-based): constant, or cosine annealing to lr / 100 at the
// schedule's last epoch.
double epochLearningRate(const TrainOptions& o, int epoch) {
  const int length = o.schedule_epochs > 0 ? o.schedule_epochs : o.epochs;
  if (!o.cosine_schedule || length <= 1) return o.learning_rate;
  const double lr_min = o.learning_rate / 100;
  const double progress = static_cast<double>(epoch - 1) / (length - 1);
  return lr_min +
         0.5 * (o.learning_rate - lr_min) * (1 + std::cos(3.14159265358979323846 * progress));
}

// A network's parameters and buffers (BatchNorm statistics), copied out or back in.
std::vector<Tensor> snapshotState(TerrainNet& net) {
  std::vector<Tensor> s;
  for (const auto& p : net->parameters()) s.push_back(p.detach().clone());
  for (const auto& b : net->buffers()) s.push_back(b.detach().clone());
  return s;
}

void restoreState(TerrainNet& net, const std::vector<Tensor>& state) {
  torch::NoGradGuard no_grad;
  std::size_t i = 0;
  for (auto& p : net->parameters()) p.copy_(state[i++]);
  for (auto& b : net->buffers()) b.copy_(state[i++]);
}

// The epoch whose weights keep_best_epoch restores: the middle one of the `window` (odd)
// consecutive epochs with the lowest mean validation loss (TrainOptions::best_epoch_window; 1:
// the lowest loss itself), windows at either end of training cut short. A noisy validation
// part's single lowest epoch can be luck rather than a better model.
class EpochChoice {
 public:
  explicit EpochChoice(int window) : half_((window - 1) / 2) {}

  // After each epoch, in order, with the network as that epoch left it.
  void add(double validation_loss, TerrainNet& net) {
    losses_.push_back(validation_loss);
    recent_.push_back(snapshotState(net));
    if (static_cast<int>(recent_.size()) > half_ + 1) recent_.pop_front();
    const int last = static_cast<int>(losses_.size());
    if (last - half_ >= 1) consider(last - half_);
  }
  // After the last epoch run: the middles whose windows the end cuts short.
  void finish() {
    const int last = static_cast<int>(losses_.size());
    for (int centre = std::max(1, last - half_ + 1); centre <= last; ++centre) consider(centre);
  }
  int epoch() const { return best_epoch_; }  // 1-based; 0 before any epoch
  const std::vector<Tensor>& state() const { return best_state_; }

 private:
  void consider(int centre) {
    const int last = static_cast<int>(losses_.size());
    const int from = std::max(1, centre - half_), to = std::min(last, centre + half_);
    double sum = 0;
    for (int e = from; e <= to; ++e) sum += losses_[e - 1];
    const double mean = sum / (to - from + 1);
    if (!(mean < best_mean_)) return;
    best_mean_ = mean;
    best_epoch_ = centre;
    best_state_ = recent_[centre - (last - static_cast<int>(recent_.size()) + 1)];
  }

  int half_;
  std::vector<double> losses_;
  std::deque<std::vector<Tensor>> recent_;  // the last half_ + 1 epochs' states
  double best_mean_ = INFINITY;
  int best_epoch_ = 0;
  std::vector<Tensor> best_state_;
};

// The mean of a network's parameters over its last `keep` epochs (TrainOptions::
// average_last_epochs); keep 0 holds nothing.
class TailAverage {
 public:
  explicit TailAverage(int keep) : keep_(keep) {}

  void add(TerrainNet& net) {
    if (keep_ <= 0) return;
    std::vector<Tensor> params;
    for (const auto& p : net->parameters()) params.push_back(p.detach().clone());
    tail_.push_back(std::move(params));
    if (static_cast<int>(tail_.size()) > keep_) tail_.pop_front();
  }
  int count() const { return static_cast<int>(tail_.size()); }

  // The network's parameters set to the mean (its buffers are left as they are).
  void writeMean(TerrainNet& net) const {
    torch::NoGradGuard no_grad;
    std::size_t i = 0;
    for (auto& p : net->parameters()) {
      auto sum = torch::zeros_like(p);
      for (const auto& epoch : tail_) sum += epoch[i];
      p.copy_(sum / static_cast<double>(tail_.size()));
      ++i;
    }
  }

 private:
  int keep_;
  std::deque<std::vector<Tensor>> tail_;
};

// BatchNorm's running statistics for the weights as they stand, which no epoch's statistics
// belong to once weights are averaged (Izmailov et al. 2018): every layer's reset, then the
// equal-weight mean over batches of the training windows `x` (without augmentation), dropout
// drawn as in training since BatchNorm follows it in the conv blocks and MC passes sample it.
// The batches are shuffled as training's are: the windows lie in recording order, and a batch
// of one recording's windows would leave the variance between recordings and classes out.
void recomputeBatchNorm(TerrainNet& net, const Tensor& x, Noise& noise) {
  constexpr int64_t kBatch = 256;
  std::vector<std::pair<torch::nn::BatchNorm1dImpl*, c10::optional<double>>> norms;
  for (const auto& m : net->modules(/*include_self=*/false)) {
    if (auto* bn = m->as<torch::nn::BatchNorm1d>()) {
      norms.emplace_back(bn, bn->options.momentum());
      bn->reset_running_stats();
      bn->options.momentum(c10::nullopt);  // a cumulative mean over the batches
    }
  }
  if (norms.empty()) return;
  torch::NoGradGuard no_grad;
  net->train();
  noise.training = true;
  const auto order = torch::randperm(x.size(0), *noise.generator, torch::kInt64);
  for (int64_t b = 0; b + 1 < x.size(0); b += kBatch) {  // BatchNorm needs two samples or more
    net->forward(x.index_select(0, order.slice(0, b, std::min(b + kBatch, x.size(0)))), noise);
  }
  for (auto& [bn, momentum] : norms) bn->options.momentum(momentum);
  noise.training = false;
  net->eval();
}

// What the temperature fit minimises at log T = u: the mean validation NLL plus the prior's
// share per observation, (u^2 / 2 sigma^2) / units (TrainOptions::temperature_prior_sigma).
struct TemperatureObjective {
  const Tensor& logits;
  const Tensor& labels;
  double penalty_per_u2 = 0;  // 1 / (2 sigma^2 units); 0 without a prior

  double operator()(double u) const {
    return temperedNll(logits, labels, std::exp(u)) + penalty_per_u2 * u * u;
  }
};

// Golden-section search for the temperature minimising the objective, on log T in
// [log 0.05, log 20] (the NLL is unimodal in T, and the prior is convex in log T).
double searchTemperature(const TemperatureObjective& f) {
  double lo = std::log(kMinTemperature), hi = std::log(kMaxTemperature);
  const double g = (std::sqrt(5.0) - 1) / 2;
  double a = hi - g * (hi - lo), b = lo + g * (hi - lo);
  double fa = f(a), fb = f(b);
  for (int it = 0; it < 40; ++it) {
    if (fa < fb) {
      hi = b, b = a, fb = fa, a = hi - g * (hi - lo);
      fa = f(a);
    } else {
      lo = a, a = b, fa = fb, b = lo + g * (hi - lo);
      fb = f(b);
    }
  }
  return std::exp((lo + hi) / 2);
}

// One epoch count in [1, epochs] per member, or none.
absl::Status checkMemberEpochs(const TrainOptions& options, std::size_t members) {
  const auto& epochs = options.member_epochs;
  if (epochs.empty()) return absl::OkStatus();
  if (epochs.size() != members) {
    return absl::InvalidArgumentError(
        absl::StrCat("member_epochs: one per member (", members, "), got ", epochs.size()));
  }
  for (std::size_t e = 0; e < epochs.size(); ++e) {
    if (epochs[e] < 1 || epochs[e] > options.epochs) {
      return absl::InvalidArgumentError(absl::StrCat(
          "member_epochs[", e, "]: ", epochs[e], " is outside [1, epochs = ", options.epochs, "]"));
    }
  }
  return absl::OkStatus();
}

// One scale in [0, 10] per member, with measured offsets only (the spread they scale).
absl::Status checkMemberOffsetScales(const TrainOptions& options, std::size_t members) {
  const auto& scales = options.member_offset_scales;
  if (scales.empty()) return absl::OkStatus();
  if (options.augment_offsets != "measured") {
    return absl::InvalidArgumentError(
        "member_offset_scales: scale the measured offsets, so augment_offsets must be measured");
  }
  if (scales.size() != members) {
    return absl::InvalidArgumentError(
        absl::StrCat("member_offset_scales: one per member (", members, "), got ", scales.size()));
  }
  for (std::size_t e = 0; e < scales.size(); ++e) {
    if (!(scales[e] >= 0 && scales[e] <= 10)) {
      return absl::InvalidArgumentError(
          absl::StrCat("member_offset_scales[", e, "]: ", scales[e], " is outside [0, 10]"));
    }
  }
  return absl::OkStatus();
}

}  // namespace

// The tensors one training run reads: inputs, labels, class weights, and what it is judged on
// (the validation windows, or the training windows when none are held out).
struct TerrainClassifier::Impl::TrainingSet {
  Tensor x, y, weights, xv, yv;
  Tensor offset_spread;  // [1, channels, 1] with augment_offsets "measured"; undefined otherwise
  std::vector<double> level_spread;  // the measured spread itself, before any scale
  bool has_validation = false;
  int validation_units = 0;  // distinct split units of the validation windows
  double kl_scale = 0;       // Flipout's KL term per training window
  int count = 0;
};

TerrainClassifier::Impl::TrainingSet TerrainClassifier::Impl::trainingSet(
    const WindowBatch& train, const WindowBatch& validation, const TrainOptions& options) const {
  TrainingSet t;
  t.x = asTensor(train.data.data(), train.count, channels, window);
  t.y = torch::tensor(train.labels, torch::kInt64);
  if (options.class_weighting) {
    const auto counts = torch::bincount(t.y, {}, classes).to(torch::kFloat32).clamp_min(1.0);
    t.weights = (counts.sum() / (counts * classes)).pow(options.class_weight_power);
  }
  t.has_validation = validation.count > 0;
  t.xv =
      t.has_validation ? asTensor(validation.data.data(), validation.count, channels, window) : t.x;
  t.yv = t.has_validation ? torch::tensor(validation.labels, torch::kInt64) : t.y;
  t.validation_units = distinctUnits(validation);
  t.kl_scale = 1.0 / static_cast<double>(train.count);
  t.count = train.count;
  if (options.augment_offsets == "measured") {
    t.level_spread = withinClassLevelSpread(train);
    t.offset_spread = scaledSpread(t.level_spread, options.augment_offset_scale);
  }
  return t;
}

Tensor TerrainClassifier::Impl::scaledSpread(const std::vector<double>& spread,
                                             double scale) const {
  std::vector<float> scaled;
  for (const double s : spread) scaled.push_back(static_cast<float>(scale * s));
  return torch::tensor(scaled).reshape({1, channels, 1});
}

// One epoch of mini-batches; the mean batch loss. `windows_seen` counts the windows trained on.
double TerrainClassifier::Impl::trainEpoch(TerrainNet& net, torch::optim::Adam& optimizer,
                                           NativeTrainer* native, const TrainingSet& t,
                                           const TrainOptions& options, Noise& noise,
                                           double& windows_seen) {
  net->train();
  noise.training = true;
  at::Generator& draws = *noise.generator;  // the member's own stream
  const auto order = torch::randperm(t.count, draws, torch::kInt64);
  const double lr =
      static_cast<torch::optim::AdamOptions&>(optimizer.param_groups()[0].options()).lr();
  double loss_sum = 0;
  int batches = 0;
  for (int64_t b = 0; b < t.count; b += options.batch_size) {
    const auto idx = order.slice(0, b, std::min<int64_t>(b + options.batch_size, t.count));
    if (idx.size(0) < 2) continue;  // BatchNorm needs more than one sample
    optimizer.zero_grad();
    auto x = t.x.index_select(0, idx);
    if (options.augment > 0 || t.offset_spread.defined()) {
      const double a = options.augment;
      const auto n = x.size(0), c = x.size(1);
      const double g = options.augment_gain < 0 ? a : options.augment_gain;
      const double noise = options.augment_noise < 0 ? 0.5 * a : options.augment_noise;
      const auto gain = 1 + g * torch::randn({n, c, 1}, draws);
      const auto unit_offset = torch::randn({n, c, 1}, draws);
      const auto offset =
          t.offset_spread.defined() ? t.offset_spread * unit_offset : 0.5 * a * unit_offset;
      // The noise is drawn even at 0, so that a spread of 0 changes nothing else's draws.
      x = x * gain + offset + noise * torch::randn(x.sizes(), draws);
    }
    if (native) {
      const auto xb = x.contiguous();
      const auto yb = t.y.index_select(0, idx).contiguous();
      loss_sum += native->step(xb.data_ptr<float>(), yb.data_ptr<std::int64_t>(),
                               static_cast<int>(idx.size(0)), lr);
      windows_seen += static_cast<double>(idx.size(0));
      ++batches;
      continue;
    }
    const auto logits = net->forward(x, noise);
    auto loss = F::cross_entropy(logits, t.y.index_select(0, idx),
                                 F::CrossEntropyFuncOptions().weight(t.weights));
    if (spec.uq_method == "flipout") loss = loss + net->kl() * t.kl_scale;
    loss.backward();
    if (options.gradient_clip > 0) {
      torch::nn::utils::clip_grad_norm_(net->parameters(), options.gradient_clip);
    }
    optimizer.step();
    loss_sum += loss.item<double>();
    windows_seen += static_cast<double>(idx.size(0));
    ++batches;
  }
  if (native) {  // as BatchNorm's own counter would have advanced
    torch::NoGradGuard no_grad;
    for (auto& b : net->named_buffers())
      if (b.key().find("num_batches_tracked") != std::string::npos) b.value().add_(batches);
  }
  return batches ? loss_sum / batches : 0;
}

// The member's native trainer where options.trainer and its spec allow one.
absl::StatusOr<std::optional<NativeTrainer>> TerrainClassifier::Impl::nativeTrainer(
    std::size_t member, const TrainingSet& t, const TrainOptions& options) {
  const ModelSpec member_spec = memberSpec(spec, static_cast<int>(member));
  const bool bf16 = options.training_precision == "bf16";
  if (!trainsNatively(member_spec, options)) {
    if (!bf16) return std::nullopt;
    return absl::InvalidArgumentError(absl::StrCat(
        "training_precision bf16: only the native trainer has it, and it does not train ",
        member_spec.architecture, " / ", member_spec.front_end, " / ", member_spec.uq_method));
  }
  NativeTrainingSetup setup;
  if (t.weights.defined()) {
    const auto w = t.weights.contiguous();
    setup.class_weights.assign(w.data_ptr<float>(), w.data_ptr<float>() + w.numel());
  }
  setup.gradient_clip = options.gradient_clip;
  setup.seed = options.seed + member * 7919;
  setup.bf16_products = bf16;
  auto trainer = NativeTrainer::create(member_spec, channels, window, classes,
                                       liveTensors(members->nets[member]), setup);
  if (!trainer.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("trainer native: ", trainer.status().message()));
  }
  return std::optional<NativeTrainer>(std::move(*trainer));
}

// Validation loss and accuracy of the network as it stands.
void TerrainClassifier::Impl::validate(TerrainNet& net, const TrainingSet& t, Noise& noise,
                                       EpochReport& er) const {
  if (!t.has_validation) {  // nothing held out: the epochs are judged by their training loss
    er.validation_loss = er.train_loss;
    er.validation_accuracy = std::nan("");
    return;
  }
  torch::NoGradGuard no_grad;
  net->eval();
  noise.training = false;
  const auto logits = net->forward(t.xv, noise);
  er.validation_loss = F::cross_entropy(logits, t.yv).item<double>();
  er.validation_accuracy = logits.argmax(1).eq(t.yv).to(torch::kFloat32).mean().item<double>();
}

// One network (an ensemble member): Adam with early stopping on the validation loss; the best
// epoch's weights restored (TrainOptions::keep_best_epoch, best_epoch_window), or the last
// epochs' averaged (average_last_epochs).
absl::Status TerrainClassifier::Impl::trainMember(std::size_t member, const TrainingSet& t,
                                                  const TrainOptions& options,
                                                  const EpochCallback& on_epoch,
                                                  TrainReport& report, double& windows_seen) {
  auto& net = members->nets[member];
  // Each member's own generator (members may train at once; see trainMembers).
  at::Generator member_generator = at::detail::createCPUGenerator(options.seed + member * 7919);
  Noise noise;
  noise.generator = &member_generator;
  torch::optim::Adam optimizer(net->parameters(), torch::optim::AdamOptions(options.learning_rate));
  // The member's own offset scale, where it has one (a copy shares t's tensors).
  TrainingSet mine = t;
  if (!options.member_offset_scales.empty() && t.offset_spread.defined())
    mine.offset_spread = scaledSpread(t.level_spread, options.member_offset_scales[member]);
  auto native = nativeTrainer(member, mine, options);
  if (!native.ok()) return native.status();
  const char* ran = *native ? "native" : "libtorch";
  if (report.trainer.empty()) {
    report.trainer = ran;
  } else if (report.trainer != ran) {
    report.trainer = "native,libtorch";
  }
  double best_loss = INFINITY;  // the raw minimum, for early stopping
  int since_best = 0;
  EpochChoice choice(options.best_epoch_window);
  TailAverage tail(options.average_last_epochs);
  const int epochs = options.member_epochs.empty() ? options.epochs : options.member_epochs[member];
  for (int epoch = 1; epoch <= epochs; ++epoch) {
    const double lr = epochLearningRate(options, epoch);
    if (lr != options.learning_rate) {
      for (auto& group : optimizer.param_groups()) {
        static_cast<torch::optim::AdamOptions&>(group.options()).lr(lr);
      }
    }
    EpochReport er;
    er.member = static_cast<int>(member);
    er.epoch = epoch;
    er.train_loss = trainEpoch(net, optimizer, *native ? &**native : nullptr, mine, options, noise,
                               windows_seen);
    er.learning_rate = lr;
    validate(net, mine, noise, er);
    tail.add(net);
    report.epochs.push_back(er);
    if (on_epoch) on_epoch(er, epochs);
    if (!std::isfinite(er.train_loss)) {
      return absl::FailedPreconditionError(absl::StrCat("training diverged (loss ", er.train_loss,
                                                        " at epoch ", epoch,
                                                        "); lower --lr or raise --gradient-clip"));
    }
    choice.add(er.validation_loss, net);
    if (er.validation_loss < best_loss) {
      best_loss = er.validation_loss;
      since_best = 0;
    } else if (++since_best >= options.patience) {
      break;
    }
  }
  choice.finish();
  report.best_epoch = choice.epoch();
  report.member_best_epochs.push_back(report.best_epoch);
  if (tail.count() > 0) {
    averageTail(net, tail, mine, noise, report);
  } else {
    // No state when no validation loss was finite: the last epoch's weights stay.
    if (options.keep_best_epoch && !choice.state().empty()) restoreState(net, choice.state());
    if (options.precise_batch_norm) recomputeBatchNorm(net, mine.x, noise);
  }
  net->eval();
  return absl::OkStatus();
}

// The member's weights set to the tail's mean, BatchNorm's statistics recomputed for them, and
// the validation loss they reach.
void TerrainClassifier::Impl::averageTail(TerrainNet& net, const TailAverage& tail,
                                          const TrainingSet& t, Noise& noise,
                                          TrainReport& report) const {
  tail.writeMean(net);
  recomputeBatchNorm(net, t.x, noise);
  EpochReport averaged;
  validate(net, t, noise, averaged);
  report.averaged_epochs = tail.count();
  report.averaged_validation_loss =
      t.has_validation ? averaged.validation_loss : std::numeric_limits<double>::quiet_NaN();
}

// The members one after another, or several at once, one per thread, when every member trains
// natively and options.threads (0: every core) allows: members share nothing but the training
// set, and each draws from its own seed, so the outcome is the same either way.
absl::Status TerrainClassifier::Impl::trainMembers(const TrainingSet& t,
                                                   const TrainOptions& options,
                                                   const EpochCallback& on_epoch,
                                                   TrainReport& report, double& windows_seen) {
  const std::size_t count = members->nets.size();
  bool all_native = true;
  for (std::size_t e = 0; e < count; ++e)
    all_native = all_native && trainsNatively(memberSpec(spec, static_cast<int>(e)), options);
  const std::size_t cores = std::max(1u, std::thread::hardware_concurrency());
  const std::size_t threads =
      std::min(count, options.threads > 0 ? static_cast<std::size_t>(options.threads) : cores);
  if (!all_native || threads < 2) {
    for (std::size_t e = 0; e < count; ++e) {
      if (auto s = trainMember(e, t, options, on_epoch, report, windows_seen); !s.ok()) return s;
    }
    return absl::OkStatus();
  }
  std::vector<TrainReport> reports(count);
  std::vector<double> seen(count, 0);
  std::vector<absl::Status> status(count);
  std::mutex callback_mutex;
  EpochCallback guarded;
  if (on_epoch) {
    guarded = [&](const EpochReport& er, int total) {
      std::lock_guard lock(callback_mutex);
      on_epoch(er, total);
    };
  }
  for (std::size_t first = 0; first < count; first += threads) {
    std::vector<std::thread> running;
    for (std::size_t e = first; e < std::min(count, first + threads); ++e) {
      running.emplace_back([&, e] {
        try {
          status[e] = trainMember(e, t, options, guarded, reports[e], seen[e]);
        } catch (const c10::Error& x) {
          status[e] =
              absl::InternalError(absl::StrCat("training failed: ", x.what_without_backtrace()));
        }
      });
    }
    for (auto& r : running) r.join();
  }
  for (std::size_t e = 0; e < count; ++e) {
    if (!status[e].ok()) return status[e];
    report.epochs.insert(report.epochs.end(), reports[e].epochs.begin(), reports[e].epochs.end());
    report.best_epoch = reports[e].best_epoch;
    report.member_best_epochs.push_back(reports[e].best_epoch);
    report.averaged_epochs = reports[e].averaged_epochs;
    report.averaged_validation_loss = reports[e].averaged_validation_loss;
    report.trainer = reports[e].trainer;
    windows_seen += seen[e];
  }
  return absl::OkStatus();
}

// Temperature scaling (Guo et al. 2017) on the validation windows: one scalar T for the logits
// of every pass, the posterior mode under TrainOptions::temperature_prior_sigma, kept only if it
// lowers the objective below T = 1's.
void TerrainClassifier::Impl::fitTemperature(const TrainingSet& t, const TrainOptions& options,
                                             TrainReport& report) {
  spec.temperature = 1.0f;
  report.temperature = 1.0;
  if (!options.fit_temperature || !t.has_validation) return;
  torch::NoGradGuard no_grad;
  generator.set_current_seed(options.seed ^ 0x5eedULL);
  const auto logits = passLogits(t.xv, passesPerPrediction(spec), isStochastic(spec)).contiguous();
  report.validation_nll_before_temperature = temperedNll(logits, t.yv, 1.0);
  const double sigma = options.temperature_prior_sigma;
  const TemperatureObjective objective{
      logits, t.yv, sigma > 0 ? 1.0 / (2 * sigma * sigma * std::max(t.validation_units, 1)) : 0};
  const double temperature = searchTemperature(objective);
  const double fitted = temperedNll(logits, t.yv, temperature);
  // Keep T = 1 unless scaling helps (the prior is 0 there).
  const bool kept = objective(std::log(temperature)) < report.validation_nll_before_temperature;
  if (kept) {
    report.temperature = temperature;
    spec.temperature = static_cast<float>(temperature);
    // As low at the bound as at the fit: a flat or still-falling objective all the way there.
    report.temperature_at_lower_bound =
        objective(std::log(kMinTemperature)) <= objective(std::log(temperature)) + 1e-6;
  }
  report.validation_nll_after_temperature =
      kept ? fitted : report.validation_nll_before_temperature;
}

absl::StatusOr<TrainReport> TerrainClassifier::train(const WindowBatch& train,
                                                     const WindowBatch& validation,
                                                     const TrainOptions& options,
                                                     const EpochCallback& on_epoch) {
  auto& d = *impl_;
  for (const WindowBatch* b : {&train, &validation}) {
    if (auto s = checkShape(*b, d.channels, d.window); !s.ok()) return s;
  }
  if (train.count < 2) return absl::InvalidArgumentError("need at least 2 training windows");
  if (options.epochs < 1 || options.batch_size < 2 || options.learning_rate <= 0 ||
      options.gradient_clip < 0 || options.patience < 1) {
    return absl::InvalidArgumentError(
        "epochs and patience must be >= 1, batch_size >= 2, learning_rate > 0, gradient_clip >= 0");
  }
  if (options.schedule_epochs != 0 && options.schedule_epochs < options.epochs) {
    return absl::InvalidArgumentError(absl::StrCat("schedule_epochs: ", options.schedule_epochs,
                                                   " is neither 0 nor >= epochs (", options.epochs,
                                                   ")"));
  }
  if (!oneOf(options.trainer, kTrainers)) {
    return absl::InvalidArgumentError(
        absl::StrCat("trainer: '", options.trainer, "' is not auto, native or libtorch"));
  }
  if (!oneOf(options.training_precision, kTrainingPrecisions)) {
    return absl::InvalidArgumentError(
        absl::StrCat("training_precision: '", options.training_precision, "' is not fp32 or bf16"));
  }
  if (!oneOf(options.augment_offsets, kAugmentOffsets)) {
    return absl::InvalidArgumentError(absl::StrCat("augment_offsets: '", options.augment_offsets,
                                                   "' is not uniform or measured"));
  }
  if (!(options.augment_offset_scale >= 0 && options.augment_offset_scale <= 10)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "augment_offset_scale: ", options.augment_offset_scale, " is outside [0, 10]"));
  }
  if (auto s = checkMemberOffsetScales(options, d.members->nets.size()); !s.ok()) return s;
  if (auto s = checkMemberEpochs(options, d.members->nets.size()); !s.ok()) return s;
  if (options.best_epoch_window < 1 || options.best_epoch_window % 2 == 0) {
    return absl::InvalidArgumentError(absl::StrCat("best_epoch_window: ", options.best_epoch_window,
                                                   " is not an odd number of epochs (1: off)"));
  }
  if (options.average_last_epochs < 0) {
    return absl::InvalidArgumentError(absl::StrCat(
        "average_last_epochs: ", options.average_last_epochs, " is negative (0: off)"));
  }
  std::lock_guard lock(d.mutex);
  if (options.threads > 0) torch::set_num_threads(options.threads);
  const auto start = std::chrono::steady_clock::now();
  try {
    const auto t = d.trainingSet(train, validation, options);
    TrainReport report;
    double windows_seen = 0;
    if (auto s = d.trainMembers(t, options, on_epoch, report, windows_seen); !s.ok()) return s;
    report.seconds =
        std::chrono::duration<double>(std::chrono::steady_clock::now() - start).count();
    report.windows_per_second = windows_seen / std::max(report.seconds, 1e-9);
    // The spread drawn with; with members' own scales, the measured one they each multiply.
    report.augment_offset_spread = t.level_spread;
    if (options.member_offset_scales.empty()) {
      for (double& s : report.augment_offset_spread) s *= options.augment_offset_scale;
    }
    d.fitTemperature(t, options, report);
    if (auto s = d.refreshFast(); !s.ok()) return absl::InternalError(s.message());
    return report;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("training failed: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<FeatureMatrix> TerrainClassifier::features(const float* windows, int count) const {
  auto& d = *impl_;
  if (count < 0) return absl::InvalidArgumentError("negative window count");
  std::unique_lock lock(d.mutex);
  if (d.fastReady() && d.fast_features) {
    const FastNetwork& net = *d.fast_features;
    lock.unlock();  // the fast path is safe to call concurrently
    FeatureMatrix out(count, net.featureCount());
    net.features(windows, count, out.data());
    return out;
  }
  try {
    torch::NoGradGuard no_grad;
    d.members->eval();
    Noise noise;
    noise.generator = &d.generator;
    FeatureMatrix out;
    for (int begin = 0; begin < count; begin += kInferenceChunk) {
      const int n = std::min(kInferenceChunk, count - begin);
      const auto x = asTensor(windows + static_cast<std::size_t>(begin) * d.channels * d.window, n,
                              d.channels, d.window);
      const auto f = d.members->nets[0]->trunk(x, noise).contiguous();
      if (out.size() == 0) out.resize(count, f.size(1));
      out.middleRows(begin, n) = Eigen::Map<const FeatureMatrix>(f.data_ptr<float>(), n, f.size(1));
    }
    return out;
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("features failed: ", e.what_without_backtrace()));
  }
}

absl::StatusOr<Prediction> TerrainClassifier::predict(const float* windows, int count,
                                                      int mc_samples) const {
  auto& d = *impl_;
  if (count < 0) return absl::InvalidArgumentError("negative window count");
  const bool sampling = isStochastic(d.spec);
  const int passes = d.spec.uq_method == "ensemble"
                         ? d.spec.ensemble_members *
                               (d.spec.member_uq == "mc-dropout" ? std::max(1, mc_samples) : 1)
                     : sampling ? std::max(1, mc_samples)
                                : 1;
  std::vector<float> probs(static_cast<std::size_t>(passes) * count * d.classes);
  std::unique_lock lock(d.mutex);
  if (d.fastReady()) {
    // Each call takes its own random stream, so concurrent calls (the server's inference
    // threads) run in parallel outside the lock and stay reproducible in call order.
    std::uint64_t call_rng = d.fast_rng;
    d.fast_rng = d.fast_rng * 6364136223846793005ULL + 1442695040888963407ULL;
    lock.unlock();
    // Passes [member][pass][window], as the LibTorch path lays them out.
    const int member_passes = passes / static_cast<int>(d.fast.size());
    for (std::size_t e = 0; e < d.fast.size(); ++e) {
      d.fast[e].predict(windows, count, member_passes, call_rng,
                        probs.data() + e * member_passes * count * d.classes);
    }
    return summarisePasses(probs.data(), passes, count, d.classes);
  }
  try {
    torch::NoGradGuard no_grad;
    d.members->eval();
    for (int begin = 0; begin < count; begin += kInferenceChunk) {
      const int n = std::min(kInferenceChunk, count - begin);
      const auto x = asTensor(windows + static_cast<std::size_t>(begin) * d.channels * d.window, n,
                              d.channels, d.window);
      // All M passes in one batch [M * n, C, W]; each pass draws its own masks/perturbations.
      const auto p =
          torch::softmax(d.passLogits(x, passes, sampling) / d.spec.temperature, 2).contiguous();
      const float* src = p.data_ptr<float>();
      for (int m = 0; m < passes; ++m) {
        std::copy(src + static_cast<std::size_t>(m) * n * d.classes,
                  src + static_cast<std::size_t>(m + 1) * n * d.classes,
                  probs.data() + (static_cast<std::size_t>(m) * count + begin) * d.classes);
      }
    }
  } catch (const c10::Error& e) {
    return absl::InternalError(absl::StrCat("inference failed: ", e.what_without_backtrace()));
  }
  return summarisePasses(probs.data(), passes, count, d.classes);
}

absl::StatusOr<Prediction> TerrainClassifier::predict(const WindowBatch& batch) const {
  if (auto s = checkShape(batch, impl_->channels, impl_->window); !s.ok()) return s;
  return predict(batch.data.data(), batch.count, impl_->spec.mc_samples);
}

const ModelSpec& TerrainClassifier::spec() const { return impl_->spec; }
int TerrainClassifier::channels() const { return impl_->channels; }
int TerrainClassifier::windowSamples() const { return impl_->window; }
int TerrainClassifier::classes() const { return impl_->classes; }
int TerrainClassifier::featureCount() const { return impl_->members->nets[0]->feature_count; }
bool TerrainClassifier::stochastic() const { return isStochastic(impl_->spec); }

}  // namespace regolith::classifier
