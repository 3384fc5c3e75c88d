#include "BlockTransformConv.h"

#include <cmath>

namespace regolith::classifier::native {
namespace {

// The transform path's small products run slower per multiply-add than the direct path's
// one large product: it must be this much cheaper to be chosen. Measured in session 16 with
// bench_models and bench_core (the paper's CNN, the defaults' ensemble, the demo's CNN): 1.4
// to 1.7 ran alike, 2.0 lost the defaults' second layer (215 -> 300 us per window).
constexpr double kTransformMargin = 1.7;
// An int16 product's multiply-add against an FP32 one (Int16Product.h: 16 per instruction
// where FMA has 8); the transforms stay FP32.
constexpr double kInt16ProductCost = 0.5;
// A BF16 product's multiply-add likewise (VDPBF16PS: 32 per instruction against 16).
constexpr double kBf16ProductCost = 0.5;

// Points of a real DFT of length n, with the three-product form of every complex bin:
// bin 0, three per bin 1 .. (n - 1) / 2, and the Nyquist bin when n is even. The first n are
// the real DFT itself (bin 0, then each bin's real and imaginary part, then Nyquist); the
// last (n - 1) / 2 are each bin's sum of the two, formed by an add rather than a product.
int pointCount(int n) { return n + (n - 1) / 2; }

// Per (filter, channel): a = sum w cos, b = sum w sin of the kernel zero-padded to n, so that
// conj(DFT(w)) = a + ib and a block's circular cross-correlation is, per bin,
// (a + ib)(Ur + iUi) = (a Ur - b Ui) + i (a Ui + b Ur) = (T1 - T2) + i (T3 - T1 - T2) with
// T1 = a Ur, T2 = b Ui, T3 = (a + b)(Ur + Ui). Outputs 0 .. block - 1 do not wrap. Point
// 2 bin - 1 holds T1's factors, 2 bin T2's, n + bin - 1 T3's; each is [out, in].
std::vector<Eigen::MatrixXf> pointWeights(const float* weight, int in, int out, int kernel, int n) {
  const int complex_bins = (n - 1) / 2;
  const double two_pi_over_n = 2 * M_PI / n;
  std::vector<Eigen::MatrixXf> points(pointCount(n), Eigen::MatrixXf::Zero(out, in));
  // cos and sin of every (bin, tap) once: per (filter, channel) they cost more than the rest
  // of building the layer (2 M calls for the paper's k = 11 layer, on every model load).
  std::vector<double> cosines(static_cast<std::size_t>(complex_bins + 1) * kernel);
  std::vector<double> sines(cosines.size());
  for (int bin = 0; bin <= complex_bins; ++bin) {
    for (int j = 0; j < kernel; ++j) {
      cosines[static_cast<std::size_t>(bin) * kernel + j] = std::cos(two_pi_over_n * bin * j);
      sines[static_cast<std::size_t>(bin) * kernel + j] = std::sin(two_pi_over_n * bin * j);
    }
  }
  for (int f = 0; f < out; ++f) {
    for (int c = 0; c < in; ++c) {
      const float* w = weight + (static_cast<std::size_t>(f) * in + c) * kernel;
      for (int bin = 0; bin <= complex_bins; ++bin) {
        double a = 0, b = 0;
        for (int j = 0; j < kernel; ++j) {
          a += w[j] * cosines[static_cast<std::size_t>(bin) * kernel + j];
          b += w[j] * sines[static_cast<std::size_t>(bin) * kernel + j];
        }
        if (bin == 0) {
          points[0](f, c) = static_cast<float>(a);
          continue;
        }
        points[2 * bin - 1](f, c) = static_cast<float>(a);
        points[2 * bin](f, c) = static_cast<float>(b);
        points[n + bin - 1](f, c) = static_cast<float>(a + b);
      }
      if (n % 2 == 0) {
        double alternating = 0;
        for (int j = 0; j < kernel; ++j) alternating += (j % 2 ? -1 : 1) * w[j];
        points[n - 1](f, c) = static_cast<float>(alternating);
      }
    }
  }
  return points;
}

// Multiply-adds per row of `length` outputs, each product priced at `product_cost` (the
// transforms' at 1); `block` 0 prices the direct product.
double cost(int in, int out, int kernel, int length, int block, double product_cost) {
  if (block <= 0) return product_cost * out * in * kernel * length;
  const int span = block + kernel - 1, points = pointCount(span);
  const int blocks = (length + block - 1) / block;
  return static_cast<double>(blocks) *
         (static_cast<double>(in) * span * span + product_cost * points * out * in +
          static_cast<double>(out) * span * block);
}

}  // namespace

int BlockTransformConv::chooseBlock(int in, int out, int kernel, int length, bool int16,
                                    bool bf16_direct) {
  if (kernel < 3) return 0;
  const double product_cost = int16 ? kInt16ProductCost : 1.0;
  const double direct_cost = bf16_direct ? kBf16ProductCost : product_cost;
  int best = 0;
  double best_cost = cost(in, out, kernel, length, 0, direct_cost) / kTransformMargin;
  for (int block = 2; block <= length && block <= 8 * kernel; ++block) {
    const double c = cost(in, out, kernel, length, block, product_cost);
    if (c < best_cost) best = block, best_cost = c;
  }
  return best;
}

BlockTransformConv::BlockTransformConv(const float* weight, int in, int out, int kernel, int length,
                                       int block, bool int16)
    : in_(in),
      out_(out),
      kernel_(kernel),
      length_(length),
      block_(block),
      span_(block + kernel - 1),
      points_(pointCount(block + kernel - 1)),
      blocks_((length + block - 1) / block) {
  const int n = span_, complex_bins = (n - 1) / 2;
  const double two_pi_over_n = 2 * M_PI / n;
  forward_.setZero(n, n);
  inverse_.setZero(n, block_);
  point_weights_ = pointWeights(weight, in, out, kernel, n);
  for (int j = 0; j < n; ++j) {
    forward_(j, 0) = 1;
    for (int bin = 1; bin <= complex_bins; ++bin) {
      forward_(j, 2 * bin - 1) = static_cast<float>(std::cos(two_pi_over_n * bin * j));  // Ur
      forward_(j, 2 * bin) = static_cast<float>(-std::sin(two_pi_over_n * bin * j));     // Ui
    }
    if (n % 2 == 0) forward_(j, n - 1) = j % 2 ? -1.f : 1.f;
  }
  // out[i] = (1/n) [R0 + 2 sum (Rr cos - Ri sin) + R_nyquist (-1)^i], with Rr = T1 - T2 and
  // Ri = T3 - T1 - T2 formed in place of T1 and T2 (apply).
  for (int i = 0; i < block_; ++i) {
    inverse_(0, i) = static_cast<float>(1.0 / n);
    for (int bin = 1; bin <= complex_bins; ++bin) {
      inverse_(2 * bin - 1, i) = static_cast<float>(2 * std::cos(two_pi_over_n * bin * i) / n);
      inverse_(2 * bin, i) = static_cast<float>(-2 * std::sin(two_pi_over_n * bin * i) / n);
    }
    if (n % 2 == 0) inverse_(n - 1, i) = static_cast<float>((i % 2 ? -1.0 : 1.0) / n);
  }
  if (int16) {
    for (const Eigen::MatrixXf& w : point_weights_) {
      const RowMatrix row_major = w;
      point_weights_int16_.emplace_back(row_major.data(), out, in, kInt16ActivationLimit);
    }
    point_weights_.clear();  // apply reads only the quantised ones (1.2 MB for the paper's k 11)
  }
}

void BlockTransformConv::apply(const float* x, int rows, float* z) const {
  const int q_count = rows * blocks_, left = (kernel_ - 1) / 2;
  // Every block's inputs: patches(c + in * q, j) for block q = row * blocks + b.
  MatrixMap patches =
      scratchMatrix(Buffer::kPatches, static_cast<Eigen::Index>(in_) * q_count, span_);
  for (int j = 0; j < span_; ++j) {
    float* column = patches.col(j).data();
    for (int r = 0; r < rows; ++r) {
      for (int b = 0; b < blocks_; ++b) {
        float* dst = column + static_cast<std::size_t>(r * blocks_ + b) * in_;
        const int s = b * block_ + j - left;
        if (s < 0 || s >= length_) {
          std::fill(dst, dst + in_, 0.f);
        } else {
          const float* src = x + (static_cast<std::size_t>(r) * length_ + s) * in_;
          std::copy(src, src + in_, dst);
        }
      }
    }
  }
  // Column p: point p of every block, [in, q]: the real DFT, then each bin's Ur + Ui.
  const int n = span_, complex_bins = (n - 1) / 2;
  MatrixMap transformed = scratchMatrix(Buffer::kTransformed, patches.rows(), points_);
  transformed.leftCols(n).noalias() = patches * forward_;
  for (int bin = 1; bin <= complex_bins; ++bin) {
    transformed.col(n + bin - 1) = transformed.col(2 * bin - 1) + transformed.col(2 * bin);
  }
  MatrixMap products =
      scratchMatrix(Buffer::kProducts, static_cast<Eigen::Index>(out_) * q_count, points_);
  if (int16()) {
    // Every block's point on its own scale (the magnitudes differ by point and by block),
    // with room for the kernel's read of a padded pair past the last column.
    const std::size_t values = static_cast<std::size_t>(in_) * q_count;
    auto* quantized = reinterpret_cast<std::int16_t*>(scratch(Buffer::kQuantized, values / 2 + 2));
    float* scales = scratch(Buffer::kScales, q_count);
    quantized[values] = quantized[values + 1] = 0;
    for (int p = 0; p < points_; ++p) {
      const Int16Weights& w = point_weights_int16_[p];
      for (int q = 0; q < q_count; ++q) {
        const float* column = transformed.col(p).data() + static_cast<std::size_t>(q) * in_;
        scales[q] =
            quantizeInt16(column, in_, w.limit(), quantized + static_cast<std::size_t>(q) * in_);
      }
      w.multiply(quantized, in_, q_count, scales, products.col(p).data(), out_);
    }
  } else {
    for (int p = 0; p < points_; ++p) {
      MatrixMap(products.col(p).data(), out_, q_count).noalias() =
          point_weights_[p] *
          Eigen::Map<const Eigen::MatrixXf>(transformed.col(p).data(), in_, q_count);
    }
  }
  // Rr = T1 - T2 into T1's column, Ri = T3 - T1 - T2 into T2's.
  for (int bin = 1; bin <= complex_bins; ++bin) {
    auto t1 = products.col(2 * bin - 1), t2 = products.col(2 * bin), t3 = products.col(n + bin - 1);
    t3 -= t1 + t2;
    t1 -= t2;
    t2 = t3;
  }
  // (f + out * q, i): output i of block q. The patches' buffer is free again.
  MatrixMap outputs = scratchMatrix(Buffer::kPatches, products.rows(), block_);
  outputs.noalias() = products.leftCols(n) * inverse_;
  for (int i = 0; i < block_; ++i) {
    const float* column = outputs.col(i).data();
    for (int r = 0; r < rows; ++r) {
      for (int b = 0; b < blocks_; ++b) {
        const int t = b * block_ + i;
        if (t >= length_) continue;
        const float* src = column + static_cast<std::size_t>(r * blocks_ + b) * out_;
        std::copy(src, src + out_, z + (static_cast<std::size_t>(r) * length_ + t) * out_);
      }
    }
  }
}

}  // namespace regolith::classifier::native
