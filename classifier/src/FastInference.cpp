// Compiled with the build machine's vector instructions. Eigen's namespace is renamed in this
// translation unit so that its wider-vector template instantiations never merge, at link time,
// with those of the rest of the build (which may assume other alignment and instructions).
// Nothing Eigen crosses this file's interface.
#define Eigen RegolithNativeEigen
#include "regolith/classifier/FastInference.h"

#include <Eigen/Core>
#include <algorithm>
#include <cmath>
#include <cstring>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace regolith::classifier {
namespace {

using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Strided = Eigen::Map<const Eigen::MatrixXf, 0, Eigen::OuterStride<>>;

constexpr int kChunkWindows = 8;  // windows per forward chunk: bounds the M x n buffers
constexpr float kBatchNormEps = 1e-5f;

struct Conv {
  int in = 0, out = 0, kernel = 0;
  RowMatrix weight;  // [out, kernel * in]; column dt * in + c, matching a time-major patch
  Eigen::VectorXf bias, scale, shift;  // BatchNorm (eval) folded into scale and shift
};

struct Lstm {
  int in = 0, units = 0;
  Eigen::MatrixXf w_ih, w_hh;  // [4u, in], [4u, u]; gates i, f, g, o as LibTorch
  Eigen::VectorXf bias;        // b_ih + b_hh
};

int pooled(int length, int pool) { return (pool > 1 && length >= pool) ? length / pool : length; }

std::uint64_t splitmix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// Inverted-dropout multipliers (0 or 1/(1-p)), four 16-bit draws per random word.
void dropoutMask(float* mask, int count, std::uint32_t threshold, float keep_scale,
                 std::uint64_t& state) {
  for (int i = 0; i < count; i += 4) {
    std::uint64_t bits = splitmix64(state);
    for (int j = 0; j < 4 && i + j < count; ++j, bits >>= 16) {
      mask[i + j] = (bits & 0xffff) >= threshold ? keep_scale : 0.f;
    }
  }
}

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
absl::StatusOr<Conv> loadConv(const NamedTensors& weights, std::size_t b, int in, int out,
                              int kernel) {
  Conv c;
  c.in = in, c.out = out, c.kernel = kernel;
  const auto p = [&](const std::string& n) { return absl::StrCat("conv", b, ".", n); };
  const auto q = [&](const std::string& n) { return absl::StrCat("bn", b, ".", n); };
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
  return c;
}

// LSTM layer l's weights (PyTorch's gate order i, f, g, o; the two biases summed).
absl::StatusOr<Lstm> loadLstm(const NamedTensors& weights, std::size_t l, int in, int units) {
  Lstm m;
  m.in = in, m.units = units;
  const auto p = [&](const std::string& n) { return absl::StrCat("lstm", l, ".", n); };
  auto w_ih = fetch(weights, p("weight_ih_l0"), {4 * m.units, m.in});
  auto w_hh = fetch(weights, p("weight_hh_l0"), {4 * m.units, m.units});
  auto b_ih = fetch(weights, p("bias_ih_l0"), {4 * m.units});
  auto b_hh = fetch(weights, p("bias_hh_l0"), {4 * m.units});
  for (const auto* s : {&w_ih, &w_hh, &b_ih, &b_hh}) {
    if (!s->ok()) return s->status();
  }
  m.w_ih = Eigen::Map<const RowMatrix>((*w_ih)->values.data(), 4 * m.units, m.in);
  m.w_hh = Eigen::Map<const RowMatrix>((*w_hh)->values.data(), 4 * m.units, m.units);
  m.bias = vec(**b_ih) + vec(**b_hh);
  return m;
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
  std::vector<Conv> convs;
  std::vector<Lstm> lstms;
  Eigen::MatrixXf head;  // [K, features]; cnn features in time-major flatten order
  Eigen::VectorXf head_bias;

  // Activations are time-major rows [rows][time][width]; rows become pass-major
  // (pass * n + window) at the first dropout, before which every pass is the same.
  struct Activations {
    std::vector<float> values;
    int rows = 0, length = 0, width = 0;
    bool expanded = false;  // rows already hold every pass
  };

  void forwardChunk(const float* windows, int n, int passes, std::uint64_t& rng, int count,
                    int begin, float* out) const;
  // The stages of forwardChunk, in order; each draws its dropout masks from `rng` in row order.
  Activations timeMajor(const float* windows, int n) const;
  void convBlock(std::size_t b, int passes, std::uint64_t& rng, Activations& a) const;
  Eigen::MatrixXf convFeatures(const Activations& a) const;
  Eigen::MatrixXf lstmFeatures(Activations& a) const;
  void dropBeforeHead(int passes, std::uint64_t& rng, Activations& a,
                      Eigen::MatrixXf& features) const;
  void softmaxHead(const Eigen::MatrixXf& features, int rows, int n, int count, int begin,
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
                                                int classes, const NamedTensors& weights) {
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
  if (spec.architecture != "lstm") {
    for (std::size_t b = 0; b < spec.filters.size(); ++b) {
      auto c = loadConv(weights, b, width, spec.filters[b], spec.kernels[b]);
      if (!c.ok()) return c.status();
      d->convs.push_back(std::move(*c));
      width = spec.filters[b];
      length = pooled(length, spec.pool);
    }
  }
  if (spec.architecture != "cnn") {
    for (std::size_t l = 0; l < spec.lstm_units.size(); ++l) {
      auto m = loadLstm(weights, l, width, spec.lstm_units[l]);
      if (!m.ok()) return m.status();
      d->lstms.push_back(std::move(*m));
      width = spec.lstm_units[l];
    }
  }
  const int features = spec.architecture == "cnn" && !d->average_pool ? width * length : width;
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
  a.values.resize(static_cast<std::size_t>(n) * window * channels);
  for (int i = 0; i < n; ++i) {
    for (int c = 0; c < channels; ++c) {
      const float* src = windows + (static_cast<std::size_t>(i) * channels + c) * window;
      for (int t = 0; t < window; ++t)
        a.values[(static_cast<std::size_t>(i) * window + t) * channels + c] = src[t];
    }
  }
  return a;
}

// Conv block b: conv (one product over all rows), bias, dropout (the paper's: after the conv
// of the first two blocks), folded batch norm, ReLU, max pool, dropout ("block": after the
// pool). The first dropout expands the rows to every pass.
void FastNetwork::Impl::convBlock(std::size_t b, int passes, std::uint64_t& rng,
                                  Activations& a) const {
  const Conv& conv = convs[b];
  const bool drop_after_pool = mc && drop_after_block;
  const bool drop = mc && !drop_after_block && b < 2;
  const bool expands = (drop || drop_after_pool) && !a.expanded;
  const int rows = a.rows, length = a.length, width = a.width;
  const int k = conv.kernel, left = (k - 1) / 2, padded_length = length + k - 1;
  std::vector<float> padded(static_cast<std::size_t>(rows) * padded_length * width, 0.f);
  for (int r = 0; r < rows; ++r) {
    std::memcpy(padded.data() + (static_cast<std::size_t>(r) * padded_length + left) * width,
                a.values.data() + static_cast<std::size_t>(r) * length * width,
                sizeof(float) * length * width);
  }
  // Column j is the patch starting at padded step j; k - 1 columns per row boundary are
  // wasted, which is cheaper than an im2col copy.
  const int columns = rows * padded_length - (k - 1);
  const Strided patches(padded.data(), k * width, columns, Eigen::OuterStride<>(width));
  Eigen::MatrixXf z(conv.out, columns);
  z.noalias() = conv.weight * patches;

  const int out_rows = expands ? rows * passes : rows;
  const int out_length = pooled(length, spec.pool), pool = length >= spec.pool ? spec.pool : 1;
  std::vector<float> next(static_cast<std::size_t>(out_rows) * out_length * conv.out);
  Eigen::MatrixXf y(conv.out, length);
  std::vector<float> mask;
  if (drop) mask.resize(static_cast<std::size_t>(conv.out) * length);
  if (drop_after_pool) mask.resize(static_cast<std::size_t>(conv.out) * out_length);
  for (int r = 0; r < out_rows; ++r) {
    const int src = r % rows;  // pass-major expansion: row m * rows + src
    y = z.middleCols(static_cast<Eigen::Index>(src) * padded_length, length);
    y.colwise() += conv.bias;
    if (drop) {
      dropoutMask(mask.data(), static_cast<int>(mask.size()), drop_threshold, keep_scale, rng);
      y.array() *= Eigen::Map<const Eigen::ArrayXXf>(mask.data(), conv.out, length);
    }
    y = ((y.array().colwise() * conv.scale.array()).colwise() + conv.shift.array()).cwiseMax(0.f);
    Eigen::Map<Eigen::MatrixXf> o(next.data() + static_cast<std::size_t>(r) * out_length * conv.out,
                                  conv.out, out_length);
    for (int t = 0; t < out_length; ++t) {
      o.col(t) = y.col(t * pool);
      for (int j = 1; j < pool; ++j) o.col(t) = o.col(t).cwiseMax(y.col(t * pool + j));
    }
    if (drop_after_pool) {
      dropoutMask(mask.data(), static_cast<int>(mask.size()), drop_threshold, keep_scale, rng);
      o.array() *= Eigen::Map<const Eigen::ArrayXXf>(mask.data(), conv.out, out_length);
    }
  }
  a.expanded = a.expanded || expands;
  a.values.swap(next);
  a.rows = out_rows, a.length = out_length, a.width = conv.out;
}

// A CNN's features per row: the time average ("gap") or the time-major flatten.
Eigen::MatrixXf FastNetwork::Impl::convFeatures(const Activations& a) const {
  if (!average_pool) {
    return Eigen::Map<const Eigen::MatrixXf>(a.values.data(), a.length * a.width, a.rows);
  }
  Eigen::MatrixXf features(a.width, a.rows);
  for (int r = 0; r < a.rows; ++r) {
    features.col(r) =
        Eigen::Map<const Eigen::MatrixXf>(
            a.values.data() + static_cast<std::size_t>(r) * a.length * a.width, a.width, a.length)
            .rowwise()
            .mean();
  }
  return features;
}

// The LSTM stack over the sequence; the last layer's final hidden state per row.
Eigen::MatrixXf FastNetwork::Impl::lstmFeatures(Activations& a) const {
  Eigen::MatrixXf features;
  const int rows = a.rows;
  for (std::size_t l = 0; l < lstms.size(); ++l) {
    const Lstm& m = lstms[l];
    const int u = m.units, steps = a.length;
    const Eigen::Map<const Eigen::MatrixXf> x(a.values.data(), m.in,
                                              static_cast<Eigen::Index>(rows) * steps);
    Eigen::MatrixXf pre(4 * u, static_cast<Eigen::Index>(rows) * steps);
    pre.noalias() = m.w_ih * x;  // every step's input projection in one product
    pre.colwise() += m.bias;
    Eigen::MatrixXf h = Eigen::MatrixXf::Zero(u, rows), c = Eigen::MatrixXf::Zero(u, rows);
    Eigen::MatrixXf gates(4 * u, rows);
    const bool keep_sequence = l + 1 < lstms.size();
    std::vector<float> sequence(keep_sequence ? static_cast<std::size_t>(rows) * steps * u : 0);
    const auto sigmoid = [](const auto& v) { return 0.5f * (0.5f * v).tanh() + 0.5f; };
    for (int t = 0; t < steps; ++t) {
      gates.noalias() = m.w_hh * h;
      gates += Strided(pre.data() + static_cast<std::size_t>(t) * 4 * u, 4 * u, rows,
                       Eigen::OuterStride<>(static_cast<Eigen::Index>(steps) * 4 * u));
      const auto i = sigmoid(gates.topRows(u).array());
      const auto f = sigmoid(gates.middleRows(u, u).array());
      const auto g = gates.middleRows(2 * u, u).array().tanh();
      const auto o = sigmoid(gates.bottomRows(u).array());
      c.array() = f * c.array() + i * g;
      h.array() = o * c.array().tanh();
      if (keep_sequence) {
        for (int r = 0; r < rows; ++r) {
          Eigen::Map<Eigen::VectorXf>(
              sequence.data() + (static_cast<std::size_t>(r) * steps + t) * u, u) = h.col(r);
        }
      }
    }
    if (keep_sequence) {
      a.values.swap(sequence);
      a.width = u;
    } else {
      features = std::move(h);
    }
  }
  return features;
}

// The dropout before the classifier of LSTM models: the LSTM ran once per window if nothing
// before it was random, so this is where the rows expand to every pass.
void FastNetwork::Impl::dropBeforeHead(int passes, std::uint64_t& rng, Activations& a,
                                       Eigen::MatrixXf& features) const {
  const int out_rows = a.expanded ? a.rows : a.rows * passes;
  Eigen::MatrixXf dropped(features.rows(), out_rows);
  std::vector<float> mask(static_cast<std::size_t>(features.rows()));
  for (int r = 0; r < out_rows; ++r) {
    dropoutMask(mask.data(), static_cast<int>(mask.size()), drop_threshold, keep_scale, rng);
    dropped.col(r) =
        features.col(r % a.rows)
            .cwiseProduct(Eigen::Map<const Eigen::VectorXf>(mask.data(), features.rows()));
  }
  features = std::move(dropped);
  a.rows = out_rows;
  a.expanded = true;
}

// Tempered softmax of the dense head, written as out[pass][begin + window][class].
void FastNetwork::Impl::softmaxHead(const Eigen::MatrixXf& features, int rows, int n, int count,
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

void FastNetwork::Impl::forwardChunk(const float* windows, int n, int passes, std::uint64_t& rng,
                                     int count, int begin, float* out) const {
  Activations a = timeMajor(windows, n);
  for (std::size_t b = 0; b < convs.size(); ++b) convBlock(b, passes, rng, a);
  Eigen::MatrixXf features = lstms.empty() ? convFeatures(a) : lstmFeatures(a);
  if (!lstms.empty() && mc) dropBeforeHead(passes, rng, a, features);
  softmaxHead(features, a.rows, n, count, begin, out);
}

void FastNetwork::predict(const float* windows, int count, int passes, std::uint64_t& rng_state,
                          float* pass_probabilities) const {
  const int effective = impl_->mc ? std::max(1, passes) : 1;
  const std::size_t stride = static_cast<std::size_t>(impl_->channels) * impl_->window;
  for (int begin = 0; begin < count; begin += kChunkWindows) {
    const int n = std::min(kChunkWindows, count - begin);
    impl_->forwardChunk(windows + begin * stride, n, effective, rng_state, count, begin,
                        pass_probabilities);
  }
}

}  // namespace regolith::classifier
