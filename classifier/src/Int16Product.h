#pragma once
// The fast path's int16 products (InferencePrecision::kInt16 in FastInference.h) for the conv
// layers: C = W B with W quantised once, per row, and B by the caller (quantizeInt16), per
// column or per row of windows, both to 16-bit integers with FP32 scales, summed exactly in
// int32 by AVX2's VPMADDWD (16 multiply-adds per instruction where an FP32 FMA has 8). The
// integer ranges are chosen so that no sum can overflow, whatever the inputs
// (kInt16ActivationLimit).
// Natively compiled: include only from natively compiled files.

#include <cstddef>
#include <cstdint>
#include <vector>

namespace regolith::classifier::native {

// Whether this build's vector unit has the 16-bit multiply-add; without it FastNetwork keeps
// its convolutions in FP32.
bool int16ProductSupported();

// The activations' integer range (+-): 13 bits, each row or column of B on its own scale. The
// weights take what the int32 sums leave (Int16Weights): up to 15 bits. Measured on the paper's
// CNN, the weights' rounding dominates the error, so 13 : 13-15 bits beat 14 : 12-13 (3x lower
// RMS probability error) and a split balanced per layer.
inline constexpr int kInt16ActivationLimit = 8191;

// Rounds n values to integers within +-limit on one scale, which it returns (value = integer *
// scale): the largest magnitude maps to `limit`.
float quantizeInt16(const float* x, std::size_t n, int limit, std::int16_t* out);

class Int16Weights {
 public:
  Int16Weights() = default;
  // weight: [rows, depth] row-major; B's integers must lie within +-activation_limit.
  Int16Weights(const float* weight, int rows, int depth, int activation_limit);

  // c[j * c_stride + r] = sum_k W(r, k) b[j * b_stride + k] * b_scales[j] for j < cols: each
  // column of B on its own scale. B must be readable to (cols - 1) * b_stride + paddedDepth()
  // (the weights past `depth` are 0).
  void multiply(const std::int16_t* b, std::size_t b_stride, int cols, const float* b_scales,
                float* c, std::size_t c_stride) const;

  int limit() const { return limit_; }
  int paddedDepth() const { return 2 * pairs_; }

 private:
  int rows_ = 0, pairs_ = 0, limit_ = 0;
  // [row block of 8][pair][row in block][2]: one register of 8 rows' pair per step.
  std::vector<std::int16_t> packed_;
  std::vector<float> scales_;  // per row, padded to whole blocks
};

}  // namespace regolith::classifier::native
