// The native trainer (NativeTrainer.h): the network's layers in order, the head, the loss, and
// the optimiser. Natively compiled (classifier/CMakeLists.txt).
#include "NativeTrainer.h"

#include <cmath>

#include "NativeEigen.h"
#include "TrainingLayers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace regolith::classifier {

using native::ConvBlockTrainer;
using native::LstmTrainer;
using native::Parameter;
using native::RowMatrix;

namespace {

// LibTorch's Adam defaults and clip_grad_norm_'s guard.
constexpr double kBeta1 = 0.9, kBeta2 = 0.999, kAdamEps = 1e-8, kClipEps = 1e-6;
}  // namespace

struct NativeTrainer::Impl {
  int channels = 0, window = 0, classes = 0;
  NativeTrainingSetup setup;
  float p = 0;
  bool average_pool = false;  // cnn's gap head; otherwise flattened (cnn) or the last step
  std::map<std::string, Parameter> parameters;  // node-stable: the layers hold pointers
  std::vector<ConvBlockTrainer> blocks;
  std::vector<LstmTrainer> lstms;
  Parameter *head_weight = nullptr, *head_bias = nullptr;
  int conv_width = 0, conv_length = 0, features = 0;
  std::uint64_t rng = 1;
  long adam_steps = 0;
  // Per step.
  std::vector<float> input, sequence, d_sequence, d_sequence_below, d_block, d_block_below;
  Eigen::MatrixXf head_input, logits, d_logits, d_head_input, head_mask;
  int windows = 0;

  absl::Status bind(const LiveTensors& tensors, const std::string& name,
                    const std::vector<std::int64_t>& shape, float** live);
  absl::Status bindParameter(const LiveTensors& tensors, const std::string& name,
                             const std::vector<std::int64_t>& shape);
  absl::Status build(const ModelSpec& spec, const LiveTensors& tensors);
  void headInput(const float* top);
  double lossGradient(const std::int64_t* labels);
  void backpropagate();
};

absl::Status NativeTrainer::Impl::bind(const LiveTensors& tensors, const std::string& name,
                                       const std::vector<std::int64_t>& shape, float** live) {
  const auto it = tensors.find(name);
  if (it == tensors.end() || !it->second.data) {
    return absl::InvalidArgumentError(absl::StrCat("missing tensor ", name));
  }
  if (it->second.shape != shape) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": shape [", absl::StrJoin(it->second.shape, ", "), "], expected [",
                     absl::StrJoin(shape, ", "), "]"));
  }
  *live = it->second.data;
  return absl::OkStatus();
}

absl::Status NativeTrainer::Impl::bindParameter(const LiveTensors& tensors, const std::string& name,
                                                const std::vector<std::int64_t>& shape) {
  float* live = nullptr;
  if (auto s = bind(tensors, name, shape, &live); !s.ok()) return s;
  std::size_t size = 1;
  for (auto d : shape) size *= static_cast<std::size_t>(d);
  parameters[name].bind(live, size);
  return absl::OkStatus();
}

absl::Status NativeTrainer::Impl::build(const ModelSpec& spec, const LiveTensors& tensors) {
  int width = channels, length = window;
  const bool conv_stack = spec.architecture != "lstm";
  for (std::size_t b = 0; conv_stack && b < spec.filters.size(); ++b) {
    const int out = spec.filters[b], k = spec.kernels[b];
    const std::string conv = absl::StrCat("conv", b, "."), bn = absl::StrCat("bn", b, ".");
    float *mean = nullptr, *var = nullptr;
    for (auto s :
         {bindParameter(tensors, conv + "weight", {out, width, k}),
          bindParameter(tensors, conv + "bias", {out}),
          bindParameter(tensors, bn + "weight", {out}), bindParameter(tensors, bn + "bias", {out}),
          bind(tensors, bn + "running_mean", {out}, &mean),
          bind(tensors, bn + "running_var", {out}, &var)}) {
      if (!s.ok()) return s;
    }
    ConvBlockTrainer::Shape shape;
    shape.in = width, shape.out = out, shape.kernel = k, shape.length = length;
    shape.pool = spec.pool, shape.p = p, shape.bf16 = setup.bf16_products;
    shape.drop_after_block = spec.dropout_at == "block";
    shape.drop_after_conv = !shape.drop_after_block && static_cast<int>(b) < kConvDropoutBlocks;
    blocks.emplace_back(shape, &parameters[conv + "weight"], &parameters[conv + "bias"],
                        &parameters[bn + "weight"], &parameters[bn + "bias"], mean, var);
    width = out, length = blocks.back().outLength();
  }
  conv_width = width, conv_length = length;
  const bool recurrent = spec.architecture != "cnn";
  for (std::size_t l = 0; recurrent && l < spec.lstm_units.size(); ++l) {
    const int u = spec.lstm_units[l];
    const std::string name = absl::StrCat("lstm", l, ".");
    for (auto s : {bindParameter(tensors, name + "weight_ih_l0", {4 * u, width}),
                   bindParameter(tensors, name + "weight_hh_l0", {4 * u, u}),
                   bindParameter(tensors, name + "bias_ih_l0", {4 * u}),
                   bindParameter(tensors, name + "bias_hh_l0", {4 * u})}) {
      if (!s.ok()) return s;
    }
    lstms.emplace_back(width, u, &parameters[name + "weight_ih_l0"],
                       &parameters[name + "weight_hh_l0"], &parameters[name + "bias_ih_l0"],
                       &parameters[name + "bias_hh_l0"]);
    width = u;
  }
  average_pool = spec.architecture == "cnn" && spec.head == "gap";
  features = recurrent || average_pool ? width : width * length;
  for (auto s : {bindParameter(tensors, "head.weight", {classes, features}),
                 bindParameter(tensors, "head.bias", {classes})}) {
    if (!s.ok()) return s;
  }
  head_weight = &parameters["head.weight"], head_bias = &parameters["head.bias"];
  return absl::OkStatus();
}

bool NativeTrainer::bf16Supported() { return native::bf16ProductSupported(); }

bool NativeTrainer::supports(const ModelSpec& spec) {
  const auto& a = spec.architecture;
  return (a == "cnn" || a == "lstm" || a == "cnn-lstm") && spec.front_end == "raw" &&
         (spec.uq_method == "none" || spec.uq_method == "mc-dropout");
}

absl::StatusOr<NativeTrainer> NativeTrainer::create(const ModelSpec& spec, int channels, int window,
                                                    int classes, const LiveTensors& tensors,
                                                    const NativeTrainingSetup& setup) {
  if (!supports(spec)) {
    return absl::InvalidArgumentError(absl::StrCat(
        "the native trainer takes cnn, lstm and cnn-lstm on raw samples with uq none or "
        "mc-dropout, not ",
        spec.architecture, " / ", spec.front_end, " / ", spec.uq_method));
  }
  if (!setup.class_weights.empty() && static_cast<int>(setup.class_weights.size()) != classes) {
    return absl::InvalidArgumentError("class_weights: one per class");
  }
  if (setup.bf16_products && !bf16Supported()) {
    return absl::InvalidArgumentError(
        "bf16 products: this build's vector unit has no BF16 dot product (AVX-512 BF16)");
  }
  auto d = std::make_unique<Impl>();
  d->channels = channels, d->window = window, d->classes = classes;
  d->setup = setup;
  d->p = setup.dropout ? spec.dropout : 0.f;
  d->rng = setup.seed;
  if (auto s = d->build(spec, tensors); !s.ok()) return s;
  return NativeTrainer(std::move(d));
}

NativeTrainer::NativeTrainer(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
NativeTrainer::NativeTrainer(NativeTrainer&&) noexcept = default;
NativeTrainer& NativeTrainer::operator=(NativeTrainer&&) noexcept = default;
NativeTrainer::~NativeTrainer() = default;

// The head's input [features, windows] from the top layer's output: the time average or the
// flattened [channel][step] (cnn), or the last step's hidden state through dropout.
void NativeTrainer::Impl::headInput(const float* top) {
  head_input.resize(features, windows);
  if (!lstms.empty()) {
    const int u = lstms.back().units();
    head_input = Eigen::Map<const Eigen::MatrixXf>(
        top + static_cast<std::size_t>(conv_length - 1) * windows * u, u, windows);
    head_mask.resize(p > 0 ? u : 0, windows);
    if (p > 0) {
      native::drawDropout(head_mask.data(), head_mask.size(), p, rng);
      head_input.array() *= head_mask.array();
    }
    return;
  }
  const int c = conv_width, t_len = conv_length;
  for (int n = 0; n < windows; ++n) {
    const Eigen::Map<const Eigen::MatrixXf> x(top + static_cast<std::size_t>(n) * t_len * c, c,
                                              t_len);
    if (average_pool) {
      head_input.col(n) = x.rowwise().mean();
    } else {  // LibTorch's flatten of [channel, step]: index channel * steps + step
      Eigen::Map<RowMatrix>(head_input.col(n).data(), c, t_len) = x;
    }
  }
}

// Class-weighted cross-entropy (LibTorch's weighted mean) and its gradient w.r.t. the logits.
double NativeTrainer::Impl::lossGradient(const std::int64_t* labels) {
  d_logits.resize(classes, windows);
  double total = 0, weights = 0;
  for (int n = 0; n < windows; ++n) {
    const auto y = static_cast<int>(labels[n]);
    const double w = setup.class_weights.empty() ? 1.0 : setup.class_weights[y];
    const auto column = logits.col(n);
    const float top = column.maxCoeff();
    const Eigen::VectorXf e = (column.array() - top).exp();
    const float sum = e.sum();
    total += w * -(column(y) - top - std::log(sum));
    weights += w;
    d_logits.col(n) = static_cast<float>(w) * e / sum;
    d_logits(y, n) -= static_cast<float>(w);
  }
  d_logits /= static_cast<float>(weights);
  return total / weights;
}

double NativeTrainer::computeGradients(const float* windows, const std::int64_t* labels,
                                       int count) {
  auto& d = *impl_;
  d.windows = count;
  const int c = d.channels, w = d.window;
  // Time-major windows; for an LSTM reading the samples, step-major right away.
  const bool samples_to_lstm = d.blocks.empty();
  d.input.resize(static_cast<std::size_t>(count) * w * c);
  for (int n = 0; n < count; ++n)
    for (int ch = 0; ch < c; ++ch)
      for (int t = 0; t < w; ++t) {
        const std::size_t at = samples_to_lstm ? static_cast<std::size_t>(t * count + n) * c + ch
                                               : static_cast<std::size_t>(n * w + t) * c + ch;
        d.input[at] = windows[static_cast<std::size_t>(n * c + ch) * w + t];
      }
  const float* top = d.input.data();
  for (auto& b : d.blocks) top = b.forward(top, count, d.p > 0, d.rng);
  if (!d.lstms.empty()) {
    const int width = d.conv_width, steps = d.conv_length;
    if (!samples_to_lstm) {  // [window][step][feature] to step-major
      d.sequence.resize(static_cast<std::size_t>(count) * steps * width);
      for (int n = 0; n < count; ++n)
        for (int t = 0; t < steps; ++t)
          std::copy_n(top + static_cast<std::size_t>(n * steps + t) * width, width,
                      d.sequence.data() + static_cast<std::size_t>(t * count + n) * width);
      top = d.sequence.data();
    }
    for (auto& l : d.lstms) top = l.forward(top, count, steps);
  }
  d.headInput(top);
  const Eigen::Map<const RowMatrix> head(d.head_weight->value, d.classes, d.features);
  d.logits.noalias() = head * d.head_input;
  d.logits.colwise() += Eigen::Map<const Eigen::VectorXf>(d.head_bias->value, d.classes);
  const double loss = d.lossGradient(labels);
  d.backpropagate();
  return loss;
}

void NativeTrainer::Impl::backpropagate() {
  const Eigen::Map<const RowMatrix> head(head_weight->value, classes, features);
  Eigen::Map<RowMatrix>(head_weight->gradient.data(), classes, features).noalias() =
      d_logits * head_input.transpose();
  Eigen::Map<Eigen::VectorXf>(head_bias->gradient.data(), classes) = d_logits.rowwise().sum();
  d_head_input.noalias() = head.transpose() * d_logits;
  const int c = conv_width, steps = conv_length;
  d_block.resize(static_cast<std::size_t>(windows) * steps * c);
  if (!lstms.empty()) {
    if (head_mask.size() > 0) d_head_input.array() *= head_mask.array();
    const int u = lstms.back().units();
    d_sequence.assign(static_cast<std::size_t>(windows) * steps * u, 0.f);
    Eigen::Map<Eigen::MatrixXf>(
        d_sequence.data() + static_cast<std::size_t>(steps - 1) * windows * u, u, windows) =
        d_head_input;
    for (std::size_t l = lstms.size(); l-- > 0;) {
      const bool below = l > 0 || !blocks.empty();
      d_sequence_below.resize(below ? static_cast<std::size_t>(windows) * steps *
                                          (l > 0 ? lstms[l - 1].units() : c)
                                    : 0);
      lstms[l].backward(d_sequence.data(), below ? d_sequence_below.data() : nullptr);
      std::swap(d_sequence, d_sequence_below);
    }
    if (blocks.empty()) return;
    for (int n = 0; n < windows; ++n)  // step-major back to [window][step][feature]
      for (int t = 0; t < steps; ++t)
        std::copy_n(d_sequence.data() + static_cast<std::size_t>(t * windows + n) * c, c,
                    d_block.data() + static_cast<std::size_t>(n * steps + t) * c);
  } else {
    for (int n = 0; n < windows; ++n) {
      Eigen::Map<Eigen::MatrixXf> g(d_block.data() + static_cast<std::size_t>(n) * steps * c, c,
                                    steps);
      if (average_pool) {
        g = (d_head_input.col(n) / static_cast<float>(steps)).replicate(1, steps);
      } else {
        g = Eigen::Map<const RowMatrix>(d_head_input.col(n).data(), c, steps);
      }
    }
  }
  for (std::size_t b = blocks.size(); b-- > 0;) {
    const bool below = b > 0;
    d_block_below.resize(below ? static_cast<std::size_t>(windows) * blocks[b - 1].outLength() *
                                     blocks[b - 1].outChannels()
                               : 0);
    blocks[b].backward(d_block.data(), below ? d_block_below.data() : nullptr);
    std::swap(d_block, d_block_below);
  }
}

const std::vector<float>& NativeTrainer::gradient(const std::string& name) const {
  return impl_->parameters.at(name).gradient;
}

double NativeTrainer::step(const float* windows, const std::int64_t* labels, int count,
                           double learning_rate) {
  const double loss = computeGradients(windows, labels, count);
  auto& d = *impl_;
  double squares = 0;
  for (const auto& [name, p] : d.parameters)
    for (float g : p.gradient) squares += static_cast<double>(g) * g;
  const double norm = std::sqrt(squares);
  const double clip = d.setup.gradient_clip > 0 ? d.setup.gradient_clip / (norm + kClipEps) : 1.0;
  const float scale = clip < 1 ? static_cast<float>(clip) : 1.f;
  ++d.adam_steps;
  const double correction1 = 1 - std::pow(kBeta1, static_cast<double>(d.adam_steps));
  const double correction2 = 1 - std::pow(kBeta2, static_cast<double>(d.adam_steps));
  const auto step_size = static_cast<float>(learning_rate / correction1);
  const auto root2 = static_cast<float>(std::sqrt(correction2));
  const auto b1 = static_cast<float>(kBeta1), b2 = static_cast<float>(kBeta2);
  const auto eps = static_cast<float>(kAdamEps);
  for (auto& [name, p] : d.parameters) {
    float *m = p.first_moment.data(), *v = p.second_moment.data(), *value = p.value;
    const float* g = p.gradient.data();
    for (std::size_t i = 0; i < p.size; ++i) {
      const float gi = g[i] * scale;
      m[i] = b1 * m[i] + (1 - b1) * gi;
      v[i] = b2 * v[i] + (1 - b2) * gi * gi;
      value[i] -= step_size * m[i] / (std::sqrt(v[i]) / root2 + eps);
    }
  }
  return loss;
}

}  // namespace regolith::classifier
