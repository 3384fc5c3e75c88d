// A conv block's forward and backward passes in training mode (TrainingLayers.h).
// Natively compiled (classifier/CMakeLists.txt).
#include <algorithm>
#include <cmath>
#include <cstring>

#include "ConvTail.h"
#include "TrainingLayers.h"

namespace regolith::classifier::native {

namespace {
constexpr float kBatchNormEps = 1e-5f;      // LibTorch's BatchNorm1d default
constexpr double kBatchNormMomentum = 0.1;  // likewise
// The element-wise steps over one column of `n` filters, branch-free and with unaliased
// pointers so that they run in vector lanes (per-window partial sums in FP32, added up in
// double across windows by the callers).
inline void biasAndSum(float* __restrict z, const float* __restrict bias,
                       const float* __restrict mask, float* __restrict sum, int n) {
  if (mask) {
    for (int f = 0; f < n; ++f) {
      const float v = (z[f] + bias[f]) * mask[f];
      z[f] = v, sum[f] += v;
    }
  } else {
    for (int f = 0; f < n; ++f) {
      const float v = z[f] + bias[f];
      z[f] = v, sum[f] += v;
    }
  }
}

inline void addSquares(const float* __restrict z, const float* __restrict mean,
                       float* __restrict squares, int n) {
  for (int f = 0; f < n; ++f) squares[f] += (z[f] - mean[f]) * (z[f] - mean[f]);
}

inline void standardise(float* __restrict z, const float* __restrict mean,
                        const float* __restrict inv_std, int n) {
  for (int f = 0; f < n; ++f) z[f] = (z[f] - mean[f]) * inv_std[f];
}

// Step j of a pool: the affine of x-hat, kept where it beats the pool's maximum so far (the
// first maximum on ties, as LibTorch's).
inline void poolStep(const float* __restrict x_hat, const float* __restrict gamma,
                     const float* __restrict beta, float* __restrict out, float* __restrict winner,
                     int j, int n) {
  if (j == 0) {
    for (int f = 0; f < n; ++f) out[f] = gamma[f] * x_hat[f] + beta[f], winner[f] = 0.f;
    return;
  }
  const auto step = static_cast<float>(j);
  for (int f = 0; f < n; ++f) {
    const float v = gamma[f] * x_hat[f] + beta[f];
    const bool better = v > out[f];
    out[f] = better ? v : out[f];
    winner[f] = better ? step : winner[f];
  }
}

inline void reluAfterPool(float* __restrict out, float* __restrict winner, int n) {
  for (int f = 0; f < n; ++f) {  // ReLU after the max: the same, and one compare
    winner[f] = out[f] > 0 ? winner[f] : -1.f;
    out[f] = out[f] > 0 ? out[f] : 0.f;
  }
}

// A step's gradient from its pool's output: where this step won the pool, else 0.
inline void gatherWinners(float* __restrict g, const float* __restrict x_hat,
                          const float* __restrict winner, const float* __restrict d_out,
                          const float* __restrict mask, float step, float* __restrict sum,
                          float* __restrict dot, int n) {
  for (int f = 0; f < n; ++f) {
    const float d = mask ? d_out[f] * mask[f] : d_out[f];
    const float v = winner[f] == step ? d : 0.f;
    g[f] = v, sum[f] += v, dot[f] += v * x_hat[f];
  }
}

// Batch norm's input gradient for one column, through the conv dropout's mask when given.
inline void normalisationStep(float* __restrict g, const float* __restrict x_hat,
                              const float* __restrict scale, const float* __restrict mean_g,
                              const float* __restrict mean_dot, const float* __restrict mask,
                              float* __restrict bias_sum, int n) {
  for (int f = 0; f < n; ++f) {
    float v = scale[f] * (g[f] - mean_g[f] - x_hat[f] * mean_dot[f]);
    if (mask) v *= mask[f];
    g[f] = v, bias_sum[f] += v;
  }
}

// Adds the FP32 partial sums of a window to the double totals and clears them.
inline void flush(std::vector<float>& partial, std::vector<double>& total) {
  for (std::size_t f = 0; f < partial.size(); ++f) total[f] += partial[f], partial[f] = 0.f;
}

}  // namespace

void drawDropout(float* multipliers, std::size_t count, float p, std::uint64_t& state) {
  // The fast path's mask hash: p is quantised to 1/65536.
  const auto threshold = static_cast<std::uint32_t>(std::lround(p * 65536.0));
  const float keep = 1.f / (1.f - p);
  const DropoutKey key(state);
  for (std::size_t i = 0; i < count; ++i) {
    multipliers[i] = key.draw(static_cast<std::uint32_t>(i)) >= threshold ? keep : 0.f;
  }
}

ConvBlockTrainer::ConvBlockTrainer(const Shape& shape, Parameter* weight, Parameter* bias,
                                   Parameter* gamma, Parameter* beta, float* running_mean,
                                   float* running_var)
    : s_(shape),
      left_((shape.kernel - 1) / 2),
      out_length_(shape.pool > 1 && shape.length >= shape.pool ? shape.length / shape.pool
                                                               : shape.length),
      weight_(weight),
      bias_(bias),
      gamma_(gamma),
      beta_(beta),
      running_mean_(running_mean),
      running_var_(running_var) {}

const float* ConvBlockTrainer::forward(const float* x, int windows, bool dropout,
                                       std::uint64_t& rng) {
  windows_ = windows;
  const int in = s_.in, out = s_.out, k = s_.kernel, length = s_.length, p = padded();
  // The windows one after another, each with its own zero padding: the product then runs over
  // all of them at once, and the k - 1 columns whose patches straddle two windows are dropped.
  input_.resize(static_cast<std::size_t>(windows) * p * in);
  for (int n = 0; n < windows; ++n) {
    float* row = input_.data() + static_cast<std::size_t>(n) * p * in;
    std::fill(row, row + left_ * in, 0.f);
    std::memcpy(row + left_ * in, x + static_cast<std::size_t>(n) * length * in,
                sizeof(float) * length * in);
    std::fill(row + (left_ + length) * in, row + p * in, 0.f);
  }
  // The weight in patch order: column dt * in + c.
  packed_.resize(out, k * in);
  for (int f = 0; f < out; ++f)
    for (int c = 0; c < in; ++c)
      for (int dt = 0; dt < k; ++dt)
        packed_(f, dt * in + c) = weight_->value[(f * in + c) * k + dt];
  normalised_.resize(static_cast<std::size_t>(columns()) * out);
  if (s_.bf16) {
    input_bf16_.resize(input_.size() + 2);  // the last patch's odd depth reads one past: 0
    toBf16(input_.data(), input_.size(), input_bf16_.data());
    input_bf16_[input_.size()] = input_bf16_[input_.size() + 1] = 0;
    a_.pack(packed_.data(), out, k * in, k * in, 1);
    a_.multiply(input_bf16_.data(), 2, in, columns(), normalised_.data(), out);
  } else {
    MatrixMap z(normalised_.data(), out, columns());
    const Strided patches(input_.data(), k * in, columns(), Eigen::OuterStride<>(in));
    z.noalias() = packed_ * patches;
  }
  normaliseAndPool(dropout, rng);
  return output_.data();
}

// Bias, the conv dropout, batch statistics, x-hat (kept for the backward pass), then the
// affine, ReLU, pooling (the winner of each pool kept) and the block dropout.
void ConvBlockTrainer::normaliseAndPool(bool dropout, std::uint64_t& rng) {
  const int out = s_.out, length = s_.length, p = padded(), n_windows = windows_;
  const std::size_t elements = static_cast<std::size_t>(n_windows) * length * out;
  const bool conv_drop = dropout && s_.drop_after_conv && s_.p > 0;
  conv_mask_.resize(conv_drop ? elements : 0);
  if (conv_drop) drawDropout(conv_mask_.data(), elements, s_.p, rng);
  const auto column = [&](int n, int t) {
    return normalised_.data() + static_cast<std::size_t>(n * p + t) * out;
  };
  std::vector<double> sum(out, 0.0), squares(out, 0.0);
  std::vector<float> partial(out, 0.f);
  for (int n = 0; n < n_windows; ++n) {
    for (int t = 0; t < length; ++t) {
      const float* m =
          conv_drop ? conv_mask_.data() + static_cast<std::size_t>(n * length + t) * out : nullptr;
      biasAndSum(column(n, t), bias_->value, m, partial.data(), out);
    }
    flush(partial, sum);
  }
  const double count = static_cast<double>(n_windows) * length;
  std::vector<float> mean(out);
  for (int f = 0; f < out; ++f) mean[f] = static_cast<float>(sum[f] / count);
  for (int n = 0; n < n_windows; ++n) {
    for (int t = 0; t < length; ++t) addSquares(column(n, t), mean.data(), partial.data(), out);
    flush(partial, squares);
  }
  inv_std_.resize(out);
  for (int f = 0; f < out; ++f) {
    const double variance = squares[f] / count;
    inv_std_[f] = static_cast<float>(1.0 / std::sqrt(variance + kBatchNormEps));
    running_mean_[f] = static_cast<float>((1 - kBatchNormMomentum) * running_mean_[f] +
                                          kBatchNormMomentum * mean[f]);
    const double unbiased = count > 1 ? variance * count / (count - 1) : variance;
    running_var_[f] = static_cast<float>((1 - kBatchNormMomentum) * running_var_[f] +
                                         kBatchNormMomentum * unbiased);
  }
  // x-hat over every column, pooled or not: each one counted in the statistics.
  for (int n = 0; n < n_windows; ++n)
    for (int t = 0; t < length; ++t) standardise(column(n, t), mean.data(), inv_std_.data(), out);
  const int pool = out_length_ == length ? 1 : s_.pool, out_length = out_length_;
  output_.resize(static_cast<std::size_t>(n_windows) * out_length * out);
  winner_.resize(output_.size());
  for (int n = 0; n < n_windows; ++n) {
    for (int t = 0; t < out_length; ++t) {
      const std::size_t at = static_cast<std::size_t>(n * out_length + t) * out;
      for (int j = 0; j < pool; ++j) {
        poolStep(column(n, t * pool + j), gamma_->value, beta_->value, output_.data() + at,
                 winner_.data() + at, j, out);
      }
      reluAfterPool(output_.data() + at, winner_.data() + at, out);
    }
  }
  const bool block_drop = dropout && s_.drop_after_block && s_.p > 0;
  block_mask_.resize(block_drop ? output_.size() : 0);
  if (block_drop) {
    drawDropout(block_mask_.data(), output_.size(), s_.p, rng);
    for (std::size_t i = 0; i < output_.size(); ++i) output_[i] *= block_mask_[i];
  }
}

// From the output's gradient to the conv output's (into grad_z_), the batch norm's and the
// bias's gradients on the way.
void ConvBlockTrainer::normalisationGradient(const float* d_out) {
  const int out = s_.out, length = s_.length, p = padded(), k = s_.kernel;
  const int pool = out_length_ == length ? 1 : s_.pool, out_length = out_length_;
  grad_z_.resize(static_cast<std::size_t>(columns() + 2 * (k - 1)) * out);
  float* dz = grad_z_.data() + static_cast<std::size_t>(k - 1) * out;
  // Zero only what no step writes: the frames and the columns between windows.
  std::fill(grad_z_.data(), dz, 0.f);
  for (int n = 0; n < windows_; ++n) {
    float* gap = dz + static_cast<std::size_t>(n * p + length) * out;
    std::fill(
        gap, std::min(gap + static_cast<std::size_t>(k - 1) * out, grad_z_.data() + grad_z_.size()),
        0.f);
  }
  const auto column = [&](int n, int t) { return static_cast<std::size_t>(n * p + t) * out; };
  // Each step's gradient gathered from its pool's winner (0 elsewhere and past the last whole
  // pool), with the sums the batch norm's gradient needs in the same pass.
  const bool block_drop = !block_mask_.empty();
  std::vector<double> sum(out, 0.0), dot(out, 0.0);
  std::vector<float> partial_sum(out, 0.f), partial_dot(out, 0.f);
  for (int n = 0; n < windows_; ++n) {
    for (int t = 0; t < length; ++t) {
      float* g = dz + column(n, t);
      const int pooled_t = t / pool;
      if (pooled_t >= out_length) {
        std::fill(g, g + out, 0.f);
        continue;
      }
      const std::size_t at = static_cast<std::size_t>(n * out_length + pooled_t) * out;
      gatherWinners(g, normalised_.data() + column(n, t), winner_.data() + at, d_out + at,
                    block_drop ? block_mask_.data() + at : nullptr,
                    static_cast<float>(t - pooled_t * pool), partial_sum.data(), partial_dot.data(),
                    out);
    }
    flush(partial_sum, sum);
    flush(partial_dot, dot);
  }
  const double count = static_cast<double>(windows_) * length;
  std::vector<float> scale(out), mean_g(out), mean_dot(out);
  for (int f = 0; f < out; ++f) {
    beta_->gradient[f] = static_cast<float>(sum[f]);
    gamma_->gradient[f] = static_cast<float>(dot[f]);
    scale[f] = gamma_->value[f] * inv_std_[f];
    mean_g[f] = static_cast<float>(sum[f] / count);
    mean_dot[f] = static_cast<float>(dot[f] / count);
  }
  std::vector<double> bias_sum(out, 0.0);
  const bool conv_drop = !conv_mask_.empty();
  for (int n = 0; n < windows_; ++n) {
    for (int t = 0; t < length; ++t) {
      const float* m =
          conv_drop ? conv_mask_.data() + static_cast<std::size_t>(n * length + t) * out : nullptr;
      normalisationStep(dz + column(n, t), normalised_.data() + column(n, t), scale.data(),
                        mean_g.data(), mean_dot.data(), m, partial_sum.data(), out);
    }
    flush(partial_sum, bias_sum);
  }
  for (int f = 0; f < out; ++f) bias_->gradient[f] = static_cast<float>(bias_sum[f]);
}

// dW_dt = dz X_dt^T for each tap dt, with X_dt the input shifted by dt: B's pairs run along
// the columns (time), so the input is re-laid as pairs of rows starting at even and at odd
// steps.
void ConvBlockTrainer::weightGradientBf16() {
  const int in = s_.in, out = s_.out, k = s_.kernel;
  const std::size_t rows = static_cast<std::size_t>(windows_) * padded();
  const std::size_t pairs = rows / 2 + 2;
  pairs_even_.assign(pairs * in * 2, 0);
  pairs_odd_.assign(pairs * in * 2, 0);
  for (std::size_t row = 0; row < rows; ++row) {
    const std::uint16_t* x = input_bf16_.data() + row * in;
    std::uint16_t* even = pairs_even_.data() + (row / 2 * in) * 2 + row % 2;
    for (int c = 0; c < in; ++c) even[2 * c] = x[c];
    if (row == 0) continue;
    std::uint16_t* odd = pairs_odd_.data() + ((row - 1) / 2 * in) * 2 + (row - 1) % 2;
    for (int c = 0; c < in; ++c) odd[2 * c] = x[c];
  }
  a_.pack(grad_z_.data() + static_cast<std::size_t>(k - 1) * out, out, columns(), 1, out);
  weight_slice_.resize(static_cast<std::size_t>(out) * in);
  for (int dt = 0; dt < k; ++dt) {
    const std::uint16_t* b =
        (dt % 2 ? pairs_odd_ : pairs_even_).data() + static_cast<std::size_t>(dt / 2) * in * 2;
    a_.multiply(b, 2 * in, 2, in, weight_slice_.data(), out);
    for (int f = 0; f < out; ++f)
      for (int c = 0; c < in; ++c)
        weight_->gradient[(f * in + c) * k + dt] = weight_slice_[c * out + f];
  }
}

// The input gradient's product (see backward) with BF16 operands.
void ConvBlockTrainer::inputGradientBf16(float* d_padded) {
  const int in = s_.in, out = s_.out, k = s_.kernel;
  grad_z_bf16_.resize(grad_z_.size() + 2);
  toBf16(grad_z_.data(), grad_z_.size(), grad_z_bf16_.data());
  grad_z_bf16_[grad_z_.size()] = grad_z_bf16_[grad_z_.size() + 1] = 0;
  a_.pack(packed_.data(), in, k * out, k * out, 1);
  a_.multiply(grad_z_bf16_.data(), 2, out, windows_ * padded(), d_padded, in);
}

void ConvBlockTrainer::backward(const float* d_out, float* d_x) {
  normalisationGradient(d_out);
  const int in = s_.in, out = s_.out, k = s_.kernel, length = s_.length, p = padded();
  if (s_.bf16) {
    weightGradientBf16();
  } else {
    const MatrixMap dz(grad_z_.data() + static_cast<std::size_t>(k - 1) * out, out, columns());
    const Strided patches(input_.data(), k * in, columns(), Eigen::OuterStride<>(in));
    packed_.noalias() = dz * patches.transpose();  // [out, k * in] in patch order
    for (int f = 0; f < out; ++f)
      for (int c = 0; c < in; ++c)
        for (int dt = 0; dt < k; ++dt)
          weight_->gradient[(f * in + c) * k + dt] = packed_(f, dt * in + c);
  }
  if (!d_x) return;
  // d_input[s] = sum over dt of W_dt^T dz[s - dt]: again one product with patches read in
  // place, from the zero-framed gradient, against the weight flipped in time.
  packed_.resize(in, k * out);
  for (int f = 0; f < out; ++f)
    for (int c = 0; c < in; ++c)
      for (int dt = 0; dt < k; ++dt)
        packed_(c, (k - 1 - dt) * out + f) = weight_->value[(f * in + c) * k + dt];
  MatrixMap d_padded = scratchMatrix(Buffer::kProducts, in, windows_ * p);
  if (s_.bf16) {
    inputGradientBf16(d_padded.data());
  } else {
    const Strided framed(grad_z_.data(), k * out, windows_ * p, Eigen::OuterStride<>(out));
    d_padded.noalias() = packed_ * framed;
  }
  for (int n = 0; n < windows_; ++n) {
    std::memcpy(d_x + static_cast<std::size_t>(n) * length * in,
                d_padded.data() + static_cast<std::size_t>(n * p + left_) * in,
                sizeof(float) * length * in);
  }
}

}  // namespace regolith::classifier::native
