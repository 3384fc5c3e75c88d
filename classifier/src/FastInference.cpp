// Compiled with the build machine's vector instructions (see NativeEigen.h, which the kernels'
// headers include before any other Eigen header).
#include "regolith/classifier/FastInference.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <memory>
#include <optional>

#include "Bf16Product.h"
#include "BlockTransformConv.h"
#include "ConvTail.h"
#include "Int16Product.h"
#include "NativeEigen.h"
#include "PackedLstm.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace regolith::classifier {
namespace {

using native::applyDropout;
using native::biasNormPool;
using native::BlockTransformConv;
using native::Buffer;
using native::DropoutKey;
using native::dropoutMultipliers;
using native::Int16Weights;
using native::MatrixMap;
using native::PackedLstm;
using native::RowMatrix;
using native::scratch;
using native::scratchMatrix;
using native::Strided;

// Rows (windows x passes) per forward chunk: enough for efficient products, few enough that
// a layer's buffers stay in the core's caches (measured on the paper's CNN: 20 rows ran 1.2x
// faster per window than 80).
constexpr int kChunkRows = 20;
constexpr float kBatchNormEps = 1e-5f;

struct Conv {
  int in = 0, out = 0, kernel = 0;
  RowMatrix weight;  // [out, kernel * in]; column dt * in + c, matching a time-major patch
  Eigen::VectorXf bias, scale, shift;           // BatchNorm (eval) folded into scale and shift
  std::optional<BlockTransformConv> transform;  // set when it beats the direct product
  std::optional<Int16Weights> int16;            // the direct product's weights in int16
  std::optional<native::Bf16Matrix> bf16;       // or in BF16
  bool runsInt16() const { return int16 || (transform && transform->int16()); }
};

// The spectrogram front end (ModelSpec.h): per channel, each frame's one-sided DFT as one
// product with a Hann-windowed basis, then log(1 + magnitude) and the folded batch norm.
struct Spectrogram {
  int frame = 0, hop = 0, bins = 0, frames = 0;
  RowMatrix basis;               // [2 bins, frame]: w[n] cos(2 pi k n / N), then w[n] sin(...)
  Eigen::VectorXf scale, shift;  // per (channel, bin), channel-major as LibTorch lays it out
};

int pooled(int length, int pool) { return (pool > 1 && length >= pool) ? length / pool : length; }

absl::StatusOr<const NamedTensor*> fetch(const NamedTensors& weights, const std::string& name,
                                         const std::vector<std::int64_t>& shape) {
  const auto it = weights.find(name);
  if (it == weights.end()) return absl::InvalidArgumentError(absl::StrCat("missing tensor ", name));
  if (it->second.shape != shape) {
    return absl::InvalidArgumentError(
        absl::StrCat(name, ": shape [", absl::StrJoin(it->second.shape, ", "), "], expected [",
                     absl::StrJoin(shape, ", "), "]"));
  }
  return &it->second;
}

Eigen::VectorXf vec(const NamedTensor& t) {
  return Eigen::Map<const Eigen::VectorXf>(t.values.data(),
                                           static_cast<Eigen::Index>(t.values.size()));
}

// Conv block b's weights, with its batch norm folded into a per-filter scale and shift.
// `conv` and `norm` name the stack's modules: "conv" / "bn" for the conv blocks, "spec_conv" /
// "spec_conv_bn" for raw+spectrogram's second stack.
absl::StatusOr<Conv> loadConv(const NamedTensors& weights, const char* conv, const char* norm,
                              std::size_t b, int in, int out, int kernel, int length,
                              const FastOptions& options) {
  const ConvAlgorithm algorithm = options.conv;
  const bool int16 =
      options.precision == InferencePrecision::kInt16 && native::int16ProductSupported();
  const bool bf16 =
      options.precision == InferencePrecision::kBf16 && native::bf16ProductSupported();
  Conv c;
  c.in = in, c.out = out, c.kernel = kernel;
  const auto p = [&](const std::string& n) { return absl::StrCat(conv, b, ".", n); };
  const auto q = [&](const std::string& n) { return absl::StrCat(norm, b, ".", n); };
  auto w = fetch(weights, p("weight"), {c.out, c.in, c.kernel});
  auto bias = fetch(weights, p("bias"), {c.out});
  auto gamma = fetch(weights, q("weight"), {c.out});
  auto beta = fetch(weights, q("bias"), {c.out});
  auto mean = fetch(weights, q("running_mean"), {c.out});
  auto var = fetch(weights, q("running_var"), {c.out});
  for (const auto* s : {&w, &bias, &gamma, &beta, &mean, &var}) {
    if (!s->ok()) return s->status();
  }
  c.weight.resize(c.out, c.kernel * c.in);
  for (int f = 0; f < c.out; ++f) {
    for (int ch = 0; ch < c.in; ++ch) {
      for (int dt = 0; dt < c.kernel; ++dt) {
        c.weight(f, dt * c.in + ch) = (*w)->values[(f * c.in + ch) * c.kernel + dt];
      }
    }
  }
  c.bias = vec(**bias);
  c.scale = vec(**gamma).array() / (vec(**var).array() + kBatchNormEps).sqrt();
  c.shift = vec(**beta).array() - vec(**mean).array() * c.scale.array();
  int block = 0;
  if (algorithm == ConvAlgorithm::kAuto)
    block = BlockTransformConv::chooseBlock(in, out, kernel, length, int16, bf16);
  if (algorithm == ConvAlgorithm::kBlockTransform) {
    block = std::max(BlockTransformConv::chooseBlock(in, out, kernel, length, int16),
                     std::min(length, kernel));
  }
  if (block > 0) {
    c.transform.emplace((*w)->values.data(), in, out, kernel, length, block, int16);
  } else if (int16) {
    c.int16.emplace(c.weight.data(), c.out, c.kernel * c.in, native::kInt16ActivationLimit);
  } else if (bf16) {
    c.bf16.emplace();
    c.bf16->pack(c.weight.data(), c.out, c.kernel * c.in, c.kernel * c.in, 1);
  }
  return c;
}

// A stack of conv blocks; `conv` / `norm` name its modules (loadConv). `width` and `length`
// are its input's on entry, its output's on return.
absl::Status loadStack(const NamedTensors& weights, const char* conv, const char* norm,
                       const std::vector<int>& filters, const std::vector<int>& kernels, int pool,
                       const FastOptions& options, int& width, int& length,
                       std::vector<Conv>& out) {
  for (std::size_t b = 0; b < filters.size(); ++b) {
    auto c = loadConv(weights, conv, norm, b, width, filters[b], kernels[b], length, options);
    if (!c.ok()) return c.status();
    out.push_back(std::move(*c));
    width = filters[b];
    length = pooled(length, pool);
  }
  return absl::OkStatus();
}

// The front end's DFT basis and folded batch norm.
absl::StatusOr<Spectrogram> loadSpectrogram(const NamedTensors& weights, const ModelSpec& spec,
                                            int channels, int window) {
  Spectrogram s;
  const SpectrogramShape shape = spectrogramShape(spec, window);
  s.frame = spec.spectrogram_frame, s.hop = spec.spectrogram_hop;
  s.bins = shape.bins, s.frames = shape.frames;
  const std::int64_t width = static_cast<std::int64_t>(channels) * s.bins;
  auto gamma = fetch(weights, "spec_bn.weight", {width});
  auto beta = fetch(weights, "spec_bn.bias", {width});
  auto mean = fetch(weights, "spec_bn.running_mean", {width});
  auto var = fetch(weights, "spec_bn.running_var", {width});
  for (const auto* t : {&gamma, &beta, &mean, &var}) {
    if (!t->ok()) return t->status();
  }
  s.scale = vec(**gamma).array() / (vec(**var).array() + kBatchNormEps).sqrt();
  s.shift = vec(**beta).array() - vec(**mean).array() * s.scale.array();
  s.basis.resize(2 * s.bins, s.frame);
  const double pi = 3.14159265358979323846;
  for (int n = 0; n < s.frame; ++n) {
    const double hann = 0.5 - 0.5 * std::cos(2 * pi * n / s.frame);  // periodic, as torch's
    for (int k = 0; k < s.bins; ++k) {
      // k n reduced mod N first keeps the angle in [0, 2 pi). The sign of the sine does not
      // matter: only the magnitude is used.
      const double angle = 2 * pi * static_cast<double>((k * n) % s.frame) / s.frame;
      s.basis(k, n) = static_cast<float>(hann * std::cos(angle));
      s.basis(s.bins + k, n) = static_cast<float>(hann * std::sin(angle));
    }
  }
  return s;
}

// LSTM layer l's weights (PyTorch's gate order i, f, g, o), packed for the cell kernel.
absl::StatusOr<PackedLstm> loadLstm(const NamedTensors& weights, std::size_t l, int in, int units,
                                    InferencePrecision precision) {
  const auto p = [&](const std::string& n) { return absl::StrCat("lstm", l, ".", n); };
  auto w_ih = fetch(weights, p("weight_ih_l0"), {4 * units, in});
  auto w_hh = fetch(weights, p("weight_hh_l0"), {4 * units, units});
  auto b_ih = fetch(weights, p("bias_ih_l0"), {4 * units});
  auto b_hh = fetch(weights, p("bias_hh_l0"), {4 * units});
  for (const auto* s : {&w_ih, &w_hh, &b_ih, &b_hh}) {
    if (!s->ok()) return s->status();
  }
  return PackedLstm((*w_ih)->values.data(), (*w_hh)->values.data(), (*b_ih)->values.data(),
                    (*b_hh)->values.data(), in, units,
                    precision == InferencePrecision::kInt16 ? native::Precision::kInt16
                                                            : native::Precision::kFp32);
}

}  // namespace

struct FastNetwork::Impl {
  ModelSpec spec;
  int channels = 0, window = 0, classes = 0;
  bool mc = false;
  bool drop_after_block = false;  // dropout_at "block"
  bool average_pool = false;      // cnn head "gap"
  std::uint32_t drop_threshold = 0;
  float keep_scale = 1;
  std::optional<Spectrogram> spectrogram;
  bool both_stacks = false;  // raw+spectrogram: convs read the samples, spectrogram_convs this
  std::vector<Conv> convs, spectrogram_convs;
  std::vector<PackedLstm> lstms;
  Eigen::MatrixXf head;  // [K, features]; cnn features in time-major flatten order
  Eigen::VectorXf head_bias;

  // Activations are time-major rows [rows][time][width] in one of two scratch buffers; rows
  // become pass-major (pass * n + window) at the first dropout, before which every pass is
  // the same.
  struct Activations {
    float* values = nullptr;
    Buffer buffer = Buffer::kActivations0;
    int rows = 0, length = 0, width = 0;
    bool expanded = false;  // rows already hold every pass
    Buffer other() const {
      return buffer == Buffer::kActivations0 ? Buffer::kActivations1 : Buffer::kActivations0;
    }
  };

  void forwardChunk(const float* windows, int n, int passes, std::uint64_t& rng, int count,
                    int begin, float* out) const;
  // Everything before the head: one column per row (pass-major); `steps` > 1 for the flatten
  // head, whose columns are time-major [step][width].
  struct HeadInput {
    MatrixMap values;
    int rows, steps;
  };
  HeadInput headInput(const float* windows, int n, int passes, std::uint64_t& rng) const;
  // The stages of forwardChunk, in order; each draws its dropout masks from `rng` in row order.
  Activations timeMajor(const float* windows, int n) const;
  Activations spectrogramTimeMajor(const float* windows, int n) const;
  void convBlock(const Conv& conv, std::size_t b, int pool, int passes, std::uint64_t& rng,
                 Activations& a) const;
  void convStack(const std::vector<Conv>& stack, int pool, int passes, std::uint64_t& rng,
                 Activations& a) const;
  MatrixMap bothStacksFeatures(const float* windows, int n, int passes, std::uint64_t& rng) const;
  static int convolve(const Conv& conv, const Activations& a, float* z);
  MatrixMap convFeatures(const Activations& a) const;
  MatrixMap lstmFeatures(Activations& a) const;
  void dropBeforeHead(int passes, std::uint64_t& rng, Activations& a, MatrixMap& features) const;
  void softmaxHead(const MatrixMap& features, int rows, int n, int count, int begin,
                   float* out) const;
};

FastNetwork::FastNetwork(std::unique_ptr<Impl> impl) : impl_(std::move(impl)) {}
FastNetwork::FastNetwork(FastNetwork&&) noexcept = default;
FastNetwork& FastNetwork::operator=(FastNetwork&&) noexcept = default;
FastNetwork::~FastNetwork() = default;

bool FastNetwork::supports(const ModelSpec& spec) {
  const auto& a = spec.architecture;
  return (a == "cnn" || a == "lstm" || a == "cnn-lstm") &&
         (spec.uq_method == "none" || spec.uq_method == "mc-dropout");
}

absl::StatusOr<FastNetwork> FastNetwork::create(const ModelSpec& spec, int channels, int window,
                                                int classes, const NamedTensors& weights,
                                                const FastOptions& options) {
  if (!supports(spec)) {
    return absl::InvalidArgumentError(
        absl::StrCat("no fast path for ", spec.architecture, " + ", spec.uq_method));
  }
  auto d = std::make_unique<Impl>();
  d->spec = spec;
  d->channels = channels, d->window = window, d->classes = classes;
  d->mc = spec.uq_method == "mc-dropout";
  d->drop_after_block = spec.dropout_at == "block";
  d->average_pool = spec.architecture == "cnn" && spec.head == "gap";
  d->drop_threshold = static_cast<std::uint32_t>(std::lround(spec.dropout * 65536.0));
  d->keep_scale = 1.f / (1.f - spec.dropout);
  int width = channels, length = window;
  int spectrogram_features = 0;
  d->both_stacks = spec.front_end == "raw+spectrogram";
  if (spec.front_end != "raw") {
    auto s = loadSpectrogram(weights, spec, channels, window);
    if (!s.ok()) return s.status();
    d->spectrogram = std::move(*s);
    int w = channels * d->spectrogram->bins, frames = d->spectrogram->frames;
    if (d->both_stacks) {
      if (auto st =
              loadStack(weights, "spec_conv", "spec_conv_bn", spec.spectrogram_filters,
                        spec.spectrogram_kernels, 1, options, w, frames, d->spectrogram_convs);
          !st.ok())
        return st;
      spectrogram_features = w;
    } else {
      width = w, length = frames;
    }
  }
  if (spec.architecture != "lstm") {
    if (auto st = loadStack(weights, "conv", "bn", spec.filters, spec.kernels, spec.pool, options,
                            width, length, d->convs);
        !st.ok())
      return st;
  }
  if (spec.architecture != "cnn") {
    for (std::size_t l = 0; l < spec.lstm_units.size(); ++l) {
      auto m = loadLstm(weights, l, width, spec.lstm_units[l], options.precision);
      if (!m.ok()) return m.status();
      d->lstms.push_back(std::move(*m));
      width = spec.lstm_units[l];
    }
  }
  const int features = (spec.architecture == "cnn" && !d->average_pool ? width * length : width) +
                       spectrogram_features;
  auto hw = fetch(weights, "head.weight", {classes, features});
  auto hb = fetch(weights, "head.bias", {classes});
  if (!hw.ok()) return hw.status();
  if (!hb.ok()) return hb.status();
  const Eigen::Map<const RowMatrix> torch_head((*hw)->values.data(), classes, features);
  if (spec.architecture == "cnn" && !d->average_pool) {
    // LibTorch flattens [channels, time] channel-major; the fast path keeps time-major rows.
    d->head.resize(classes, features);
    for (int k = 0; k < classes; ++k) {
      for (int c = 0; c < width; ++c) {
        for (int t = 0; t < length; ++t) d->head(k, t * width + c) = torch_head(k, c * length + t);
      }
    }
  } else {
    d->head = torch_head;
  }
  d->head_bias = vec(**hb);
  return FastNetwork(std::move(d));
}

FastNetwork::Impl::Activations FastNetwork::Impl::timeMajor(const float* windows, int n) const {
  Activations a;
  a.rows = n, a.length = window, a.width = channels;
  a.values = scratch(a.buffer, static_cast<std::size_t>(n) * window * channels);
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < channels; ++c) {
      const float* src = windows + (static_cast<std::size_t>(i) * channels + c) * window;
      for (int t = 0; t < window; ++t)
        a.values[(static_cast<std::size_t>(i) * window + t) * channels + c] = src[t];
    }
  }
  return a;
}

// The spectrogram of every row, time-major: row i, frame f, column c bins + k.
FastNetwork::Impl::Activations FastNetwork::Impl::spectrogramTimeMajor(const float* windows,
                                                                       int n) const {
  const Spectrogram& s = *spectrogram;
  Activations a;
  a.rows = n, a.length = s.frames, a.width = channels * s.bins;
  a.values = scratch(a.buffer, static_cast<std::size_t>(n) * a.length * a.width);
  MatrixMap z = scratchMatrix(Buffer::kConvolved, 2 * s.bins, s.frames);
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < channels; ++c) {
      // Frame f is the `frame` samples from f * hop: a strided view, no copy.
      const Strided frames(windows + (static_cast<std::size_t>(i) * channels + c) * window, s.frame,
                           s.frames, Eigen::OuterStride<>(s.hop));
      z.noalias() = s.basis * frames;
      for (int f = 0; f < s.frames; ++f) {
        float* out = a.values + (static_cast<std::size_t>(i) * s.frames + f) * a.width + c * s.bins;
        for (int k = 0; k < s.bins; ++k) {
          const float re = z(k, f), im = z(s.bins + k, f);
          const int j = c * s.bins + k;
          out[k] = std::log1p(std::sqrt(re * re + im * im)) * s.scale[j] + s.shift[j];
        }
      }
    }
  }
  return a;
}

// The convolution of every row, without bias, into z [out, columns]; returns the column
// stride of rows.
int FastNetwork::Impl::convolve(const Conv& conv, const Activations& a, float* z) {
  const int rows = a.rows, length = a.length, width = a.width;
  if (conv.transform) {
    conv.transform->apply(a.values, rows, z);
    return length;
  }
  const int k = conv.kernel, left = (k - 1) / 2, padded_length = length + k - 1;
  const std::size_t row_floats = static_cast<std::size_t>(padded_length) * width;
  // Column j is the patch starting at padded step j; k - 1 columns per row boundary are
  // wasted, which is cheaper than an im2col copy.
  const int columns = rows * padded_length - (k - 1);
  if (conv.int16) {
    // The same padded rows in int16, each row (window and pass) on its own scale, plus the
    // padded pair the last patch reads; a patch's column takes its row's scale.
    const std::size_t n = rows * row_floats;
    auto* padded = reinterpret_cast<std::int16_t*>(scratch(Buffer::kQuantized, n / 2 + 2));
    float* scales = scratch(Buffer::kScales, static_cast<std::size_t>(rows) * padded_length);
    for (int r = 0; r < rows; ++r) {
      std::int16_t* row = padded + r * row_floats;
      const float* values = a.values + static_cast<std::size_t>(r) * length * width;
      const std::size_t count = static_cast<std::size_t>(length) * width;
      std::fill(row, row + left * width, std::int16_t{0});
      const float scale =
          native::quantizeInt16(values, count, conv.int16->limit(), row + left * width);
      std::fill(row + (left + length) * width, row + row_floats, std::int16_t{0});
      std::fill(scales + r * padded_length, scales + (r + 1) * padded_length, scale);
    }
    padded[n] = padded[n + 1] = 0;
    conv.int16->multiply(padded, width, columns, scales, z, conv.out);
    return padded_length;
  }
  if (conv.bf16) {  // the same padded rows in BF16, and the pair the last patch reads past
    const std::size_t n = rows * row_floats;
    auto* padded = reinterpret_cast<std::uint16_t*>(scratch(Buffer::kQuantized, n / 2 + 2));
    for (int r = 0; r < rows; ++r) {
      std::uint16_t* row = padded + r * row_floats;
      std::fill(row, row + left * width, std::uint16_t{0});
      native::toBf16(a.values + static_cast<std::size_t>(r) * length * width,
                     static_cast<std::size_t>(length) * width, row + left * width);
      std::fill(row + (left + length) * width, row + row_floats, std::uint16_t{0});
    }
    padded[n] = padded[n + 1] = 0;
    conv.bf16->multiply(padded, 2, width, columns, z, conv.out);
    return padded_length;
  }
  float* padded = scratch(Buffer::kPadded, rows * row_floats);
  for (int r = 0; r < rows; ++r) {
    float* row = padded + r * row_floats;
    std::fill(row, row + left * width, 0.f);
    std::memcpy(row + left * width, a.values + static_cast<std::size_t>(r) * length * width,
                sizeof(float) * length * width);
    std::fill(row + (left + length) * width, row + row_floats, 0.f);
  }
  const Strided patches(padded, k * width, columns, Eigen::OuterStride<>(width));
  MatrixMap(z, conv.out, columns).noalias() = conv.weight * patches;
  return padded_length;
}

// Conv block b: conv (one product over all rows, or the block transform), bias, dropout (the
// paper's: after the conv of the first two blocks), folded batch norm, ReLU, max pool, dropout
// ("block": after the pool). The first dropout expands the rows to every pass.
void FastNetwork::Impl::convBlock(const Conv& conv, std::size_t b, int pool_size, int passes,
                                  std::uint64_t& rng, Activations& a) const {
  const bool drop_after_pool = mc && drop_after_block;
  const bool drop = mc && !drop_after_block && static_cast<int>(b) < kConvDropoutBlocks;
  const bool expands = (drop || drop_after_pool) && !a.expanded;
  const int rows = a.rows, length = a.length;
  const std::size_t padded_columns = static_cast<std::size_t>(rows) * (length + conv.kernel);
  float* z = scratch(Buffer::kConvolved, padded_columns * conv.out);
  const int row_stride = convolve(conv, a, z);

  const int out_rows = expands ? rows * passes : rows;
  const int out_length = pooled(length, pool_size), pool = length >= pool_size ? pool_size : 1;
  float* next = scratch(a.other(), static_cast<std::size_t>(out_rows) * out_length * conv.out);
  const int used = conv.out * out_length * pool;  // z's elements that reach the pool
  float* multipliers = drop ? scratch(Buffer::kDropout, used) : nullptr;
  for (int r = 0; r < out_rows; ++r) {
    const int src = r % rows;  // pass-major expansion: row m * rows + src
    const float* zr = z + static_cast<std::size_t>(src) * row_stride * conv.out;
    float* o = next + static_cast<std::size_t>(r) * out_length * conv.out;
    if (drop) {
      dropoutMultipliers(multipliers, used, drop_threshold, keep_scale, DropoutKey(rng));
    }
    biasNormPool(zr, drop ? multipliers : nullptr, conv.out, pool, out_length, conv.bias.data(),
                 conv.scale.data(), conv.shift.data(), o);
    if (drop_after_pool) {
      applyDropout(o, conv.out * out_length, drop_threshold, keep_scale, rng);
    }
  }
  a.expanded = a.expanded || expands;
  a.values = next, a.buffer = a.other();
  a.rows = out_rows, a.length = out_length, a.width = conv.out;
}

// A CNN's features per row: the time average ("gap") or the time-major flatten (in place).
MatrixMap FastNetwork::Impl::convFeatures(const Activations& a) const {
  if (!average_pool) return MatrixMap(a.values, a.length * a.width, a.rows);
  MatrixMap features = scratchMatrix(Buffer::kFeatures, a.width, a.rows);
  for (int r = 0; r < a.rows; ++r) {
    features.col(r) =
        Eigen::Map<const Eigen::MatrixXf>(
            a.values + static_cast<std::size_t>(r) * a.length * a.width, a.width, a.length)
            .rowwise()
            .mean();
  }
  return features;
}

// The LSTM stack over the sequence; the last layer's final hidden state per row.
MatrixMap FastNetwork::Impl::lstmFeatures(Activations& a) const {
  const int rows = a.rows;
  MatrixMap h = scratchMatrix(Buffer::kFeatures, lstms.back().units(), rows);
  for (std::size_t l = 0; l < lstms.size(); ++l) {
    const PackedLstm& m = lstms[l];
    const bool keep_sequence = l + 1 < lstms.size();
    float* sequence =
        keep_sequence ? scratch(a.other(), static_cast<std::size_t>(rows) * a.length * m.units())
                      : nullptr;
    m.run(a.values, rows, a.length, keep_sequence ? nullptr : h.data(), sequence);
    if (keep_sequence) {
      a.values = sequence, a.buffer = a.other();
      a.width = m.units();
    }
  }
  return h;
}

// The dropout before the classifier of LSTM models: the LSTM ran once per window if nothing
// before it was random, so this is where the rows expand to every pass.
void FastNetwork::Impl::dropBeforeHead(int passes, std::uint64_t& rng, Activations& a,
                                       MatrixMap& features) const {
  const int out_rows = a.expanded ? a.rows : a.rows * passes;
  MatrixMap dropped(scratch(a.other(), static_cast<std::size_t>(features.rows()) * out_rows),
                    features.rows(), out_rows);
  for (int r = 0; r < out_rows; ++r) {
    dropped.col(r) = features.col(r % a.rows);
    applyDropout(dropped.col(r).data(), static_cast<int>(features.rows()), drop_threshold,
                 keep_scale, rng);
  }
  new (&features) MatrixMap(dropped.data(), dropped.rows(), dropped.cols());
  a.buffer = a.other();
  a.rows = out_rows;
  a.expanded = true;
}

// Tempered softmax of the dense head, written as out[pass][begin + window][class].
void FastNetwork::Impl::softmaxHead(const MatrixMap& features, int rows, int n, int count,
                                    int begin, float* out) const {
  Eigen::MatrixXf logits = head * features;
  logits.colwise() += head_bias;
  logits /= spec.temperature;
  for (int r = 0; r < rows; ++r) {
    auto col = logits.col(r);
    col = (col.array() - col.maxCoeff()).exp();
    col /= col.sum();
    const int pass = r / n, i = r % n;
    std::copy(col.data(), col.data() + classes,
              out + (static_cast<std::size_t>(pass) * count + begin + i) * classes);
  }
}

void FastNetwork::Impl::convStack(const std::vector<Conv>& stack, int pool, int passes,
                                  std::uint64_t& rng, Activations& a) const {
  for (std::size_t b = 0; b < stack.size(); ++b) convBlock(stack[b], b, pool, passes, rng, a);
}

// raw+spectrogram: the samples' stack and the spectrogram's, their time averages stacked in
// the head's order. Both stacks drop from their first block, so both expand to every pass.
MatrixMap FastNetwork::Impl::bothStacksFeatures(const float* windows, int n, int passes,
                                                std::uint64_t& rng) const {
  Activations raw = timeMajor(windows, n);
  convStack(convs, spec.pool, passes, rng, raw);
  const int raw_width = raw.width;
  const int width = raw_width + spectrogram_convs.back().out;
  MatrixMap stacked = scratchMatrix(Buffer::kStackedFeatures, width, raw.rows);
  stacked.topRows(raw_width) = convFeatures(raw);
  Activations frequency = spectrogramTimeMajor(windows, n);
  convStack(spectrogram_convs, 1, passes, rng, frequency);
  stacked.bottomRows(width - raw_width) = convFeatures(frequency);
  return stacked;
}

FastNetwork::Impl::HeadInput FastNetwork::Impl::headInput(const float* windows, int n, int passes,
                                                          std::uint64_t& rng) const {
  if (both_stacks) {
    const MatrixMap features = bothStacksFeatures(windows, n, passes, rng);
    return {features, static_cast<int>(features.cols()), 1};
  }
  Activations a = spectrogram ? spectrogramTimeMajor(windows, n) : timeMajor(windows, n);
  convStack(convs, spec.pool, passes, rng, a);
  MatrixMap features = lstms.empty() ? convFeatures(a) : lstmFeatures(a);
  if (!lstms.empty() && mc) dropBeforeHead(passes, rng, a, features);
  return {features, a.rows, lstms.empty() && !average_pool ? a.length : 1};
}

void FastNetwork::Impl::forwardChunk(const float* windows, int n, int passes, std::uint64_t& rng,
                                     int count, int begin, float* out) const {
  const HeadInput h = headInput(windows, n, passes, rng);
  softmaxHead(h.values, h.rows, n, count, begin, out);
}

int FastNetwork::featureCount() const { return static_cast<int>(impl_->head.cols()); }

void FastNetwork::features(const float* windows, int count, float* out) const {
  const std::size_t stride = static_cast<std::size_t>(impl_->channels) * impl_->window;
  const int f = featureCount();
  std::uint64_t rng = 1;  // draws nothing where the network has no dropout
  for (int begin = 0; begin < count; begin += kChunkRows) {
    const int n = std::min(kChunkRows, count - begin);
    const Impl::HeadInput h = impl_->headInput(windows + begin * stride, n, 1, rng);
    const int steps = h.steps, width = f / steps;
    for (int i = 0; i < n; ++i) {
      const float* column = h.values.col(i).data();
      float* o = out + static_cast<std::size_t>(begin + i) * f;
      // Time-major [step][width] back to LibTorch's flatten of [width][step].
      for (int t = 0; t < steps; ++t)
        for (int c = 0; c < width; ++c) o[c * steps + t] = column[t * width + c];
    }
  }
}

std::vector<int> FastNetwork::transformBlocks() const {
  std::vector<int> blocks;
  for (const Conv& c : impl_->convs) blocks.push_back(c.transform ? c.transform->block() : 0);
  return blocks;
}

InferencePrecision FastNetwork::precision() const {
  for (const auto* stack : {&impl_->convs, &impl_->spectrogram_convs}) {
    for (const Conv& c : *stack) {
      if (c.runsInt16()) return InferencePrecision::kInt16;
      if (c.bf16) return InferencePrecision::kBf16;
    }
  }
  for (const PackedLstm& m : impl_->lstms) {
    if (m.precision() == native::Precision::kInt16) return InferencePrecision::kInt16;
  }
  return InferencePrecision::kFp32;
}

void FastNetwork::predict(const float* windows, int count, int passes, std::uint64_t& rng_state,
                          float* pass_probabilities) const {
  const int effective = impl_->mc ? std::max(1, passes) : 1;
  const std::size_t stride = static_cast<std::size_t>(impl_->channels) * impl_->window;
  const int chunk = std::max(1, kChunkRows / effective);
  for (int begin = 0; begin < count; begin += chunk) {
    const int n = std::min(chunk, count - begin);
    impl_->forwardChunk(windows + begin * stride, n, effective, rng_state, count, begin,
                        pass_probabilities);
  }
}

}  // namespace regolith::classifier
