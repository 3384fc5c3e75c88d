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
  MatrixMap z(normalised_.data(), out, columns());
  const Strided patches(input_.data(), k * in, columns(), Eigen::OuterStride<>(in));
  z.noalias() = packed_ * patches;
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
  const float* bias = bias_->value;
  std::vector<double> sum(out, 0.0), squares(out, 0.0);
  for (int n = 0; n < n_windows; ++n) {
    for (int t = 0; t < length; ++t) {
      float* z = normalised_.data() + static_cast<std::size_t>(n * p + t) * out;
      const float* m =
          conv_drop ? conv_mask_.data() + static_cast<std::size_t>(n * length + t) * out : nullptr;
      for (int f = 0; f < out; ++f) {
        z[f] = m ? (z[f] + bias[f]) * m[f] : z[f] + bias[f];
        sum[f] += z[f];
      }
    }
  }
  const double count = static_cast<double>(n_windows) * length;
  std::vector<float> mean(out);
  for (int f = 0; f < out; ++f) mean[f] = static_cast<float>(sum[f] / count);
  for (int n = 0; n < n_windows; ++n) {
    for (int t = 0; t < length; ++t) {
      const float* z = normalised_.data() + static_cast<std::size_t>(n * p + t) * out;
      for (int f = 0; f < out; ++f) squares[f] += (z[f] - mean[f]) * (z[f] - mean[f]);
    }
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
  for (int n = 0; n < n_windows; ++n) {
    for (int t = 0; t < length; ++t) {
      float* z = normalised_.data() + static_cast<std::size_t>(n * p + t) * out;
      for (int f = 0; f < out; ++f) z[f] = (z[f] - mean[f]) * inv_std_[f];
    }
  }
  const int pool = out_length_ == length ? 1 : s_.pool, out_length = out_length_;
  const float *gamma = gamma_->value, *beta = beta_->value;
  output_.resize(static_cast<std::size_t>(n_windows) * out_length * out);
  winner_.resize(output_.size());
  for (int n = 0; n < n_windows; ++n) {
    for (int t = 0; t < out_length; ++t) {
      const std::size_t at = static_cast<std::size_t>(n * out_length + t) * out;
      float* o = output_.data() + at;
      float* w = winner_.data() + at;
      for (int j = 0; j < pool; ++j) {
        const float* z = normalised_.data() + static_cast<std::size_t>(n * p + t * pool + j) * out;
        for (int f = 0; f < out; ++f) {
          const float v = gamma[f] * z[f] + beta[f];
          const bool better = j == 0 || v > o[f];  // the first maximum, as LibTorch's
          o[f] = better ? v : o[f];
          w[f] = better ? static_cast<float>(j) : w[f];
        }
      }
      for (int f = 0; f < out; ++f) {  // ReLU after the max: the same, and one compare
        w[f] = o[f] > 0 ? w[f] : -1.f;
        o[f] = std::max(o[f], 0.f);
      }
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
  grad_z_.assign(static_cast<std::size_t>(columns() + 2 * (k - 1)) * out, 0.f);
  float* dz = grad_z_.data() + static_cast<std::size_t>(k - 1) * out;
  const bool block_drop = !block_mask_.empty();
  for (int n = 0; n < windows_; ++n) {
    for (int t = 0; t < out_length; ++t) {
      const std::size_t at = static_cast<std::size_t>(n * out_length + t) * out;
      for (int f = 0; f < out; ++f) {
        const int w = static_cast<int>(winner_[at + f]);
        if (w < 0) continue;
        const float g = block_drop ? d_out[at + f] * block_mask_[at + f] : d_out[at + f];
        dz[static_cast<std::size_t>(n * p + t * pool + w) * out + f] = g;
      }
    }
  }
  std::vector<double> sum(out, 0.0), dot(out, 0.0);
  for (int n = 0; n < windows_; ++n) {
    for (int t = 0; t < length; ++t) {
      const std::size_t column = static_cast<std::size_t>(n * p + t) * out;
      const float *g = dz + column, *x_hat = normalised_.data() + column;
      for (int f = 0; f < out; ++f) sum[f] += g[f], dot[f] += g[f] * x_hat[f];
    }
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
      const std::size_t column = static_cast<std::size_t>(n * p + t) * out;
      float* g = dz + column;
      const float* x_hat = normalised_.data() + column;
      const float* m =
          conv_drop ? conv_mask_.data() + static_cast<std::size_t>(n * length + t) * out : nullptr;
      for (int f = 0; f < out; ++f) {
        float v = scale[f] * (g[f] - mean_g[f] - x_hat[f] * mean_dot[f]);
        if (m) v *= m[f];
        g[f] = v;
        bias_sum[f] += v;
      }
    }
  }
  for (int f = 0; f < out; ++f) bias_->gradient[f] = static_cast<float>(bias_sum[f]);
}

void ConvBlockTrainer::backward(const float* d_out, float* d_x) {
  normalisationGradient(d_out);
  const int in = s_.in, out = s_.out, k = s_.kernel, length = s_.length, p = padded();
  const MatrixMap dz(grad_z_.data() + static_cast<std::size_t>(k - 1) * out, out, columns());
  const Strided patches(input_.data(), k * in, columns(), Eigen::OuterStride<>(in));
  packed_.noalias() = dz * patches.transpose();  // [out, k * in] in patch order
  for (int f = 0; f < out; ++f)
    for (int c = 0; c < in; ++c)
      for (int dt = 0; dt < k; ++dt)
        weight_->gradient[(f * in + c) * k + dt] = packed_(f, dt * in + c);
  if (!d_x) return;
  // d_input[s] = sum over dt of W_dt^T dz[s - dt]: again one product with patches read in
  // place, from the zero-framed gradient, against the weight flipped in time.
  packed_.resize(in, k * out);
  for (int f = 0; f < out; ++f)
    for (int c = 0; c < in; ++c)
      for (int dt = 0; dt < k; ++dt)
        packed_(c, (k - 1 - dt) * out + f) = weight_->value[(f * in + c) * k + dt];
  const Strided framed(grad_z_.data(), k * out, windows_ * p, Eigen::OuterStride<>(out));
  MatrixMap d_padded = scratchMatrix(Buffer::kProducts, in, windows_ * p);
  d_padded.noalias() = packed_ * framed;
  for (int n = 0; n < windows_; ++n) {
    std::memcpy(d_x + static_cast<std::size_t>(n) * length * in,
                d_padded.data() + static_cast<std::size_t>(n * p + left_) * in,
                sizeof(float) * length * in);
  }
}

}  // namespace regolith::classifier::native
