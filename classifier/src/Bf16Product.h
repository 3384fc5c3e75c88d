#pragma once
// Matrix products with BF16 operands and FP32 sums for the native trainer's convolutions
// (NativeTrainer.h, training_precision "bf16"): AVX-512 BF16's VDPBF16PS does 32 multiply-adds
// per instruction where an FP32 FMA does 16, the rounding of mixed-precision training (8-bit
// mantissas in, FP32 accumulation and FP32 master weights, as PyTorch's bf16 autocast).
// A is packed once per product; B is read in place as pairs of BF16 values, which is how a
// convolution's patches (and its gradients' patches) lie in a time-major buffer.
// Natively compiled: include only from natively compiled files.

#include <cstddef>
#include <cstdint>
#include <vector>

namespace regolith::classifier::native {

// Whether this build's vector unit has VDPBF16PS (AVX-512 BF16); without it the trainer's
// products stay FP32.
bool bf16ProductSupported();

// Rounds n floats to BF16 (to nearest, ties to even).
void toBf16(const float* x, std::size_t n, std::uint16_t* out);

class Bf16Matrix {
 public:
  Bf16Matrix() = default;
  // A (rows x depth), element (r, k) at a[r * row_stride + k * depth_stride]; depth is padded
  // to whole pairs with zeros.
  void pack(const float* a, int rows, int depth, std::ptrdiff_t row_stride,
            std::ptrdiff_t depth_stride);

  // c[j * c_stride + r] = sum_k A(r, k) B(k, j) for r < rows, j < cols, where B's pair p of
  // column j (elements 2p and 2p + 1) is the two BF16 values at b + p * pair_stride +
  // j * col_stride. B must be readable, and finite, over every pair of paddedDepth().
  void multiply(const std::uint16_t* b, std::ptrdiff_t pair_stride, std::ptrdiff_t col_stride,
                int cols, float* c, std::ptrdiff_t c_stride) const;

  int rows() const { return rows_; }
  int pairs() const { return pairs_; }

 private:
  int rows_ = 0, pairs_ = 0;
  // [block of 16 rows][pair][row in block][2]: one register holds 16 rows' pair.
  std::vector<std::uint16_t> packed_;
};

}  // namespace regolith::classifier::native
