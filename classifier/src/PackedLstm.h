#pragma once
// One LSTM layer (LibTorch's gate order i, f, g, o) packed for the vector unit: the weights
// are laid out so that one register tile holds all four gates of a group of units for a few
// rows, the recurrent and input products of a step accumulate there together, and the cell
// update (sigmoids, tanh, c and h) happens in registers right after. No per-step matrix
// product, pass over the gates, weight repack or buffer of input projections (which cost more
// in memory traffic than in arithmetic).
// Natively compiled: include only from natively compiled files.

#include <cstdint>
#include <vector>

#include "NativeEigen.h"

namespace regolith::classifier::native {

// The arithmetic of the recurrent product: FP32, or 16-bit integers (VPMADDWD: twice the
// multiply-adds per instruction of an FP32 FMA) with per-row weight scales and a fixed scale
// for h, which lies in (-1, 1). Both operands keep 13-14 bits, chosen so that no int32 sum
// can overflow; the gates, c and h stay FP32.
enum class Precision { kFp32, kInt16 };

class PackedLstm {
 public:
  // LibTorch's tensors: w_ih [4u, in], w_hh [4u, u] row-major, biases [4u]. kInt16 falls back
  // to FP32 where the build's vector unit has no 16-bit multiply-add or where FP32 is as wide
  // (AVX-512; int16Supported()).
  PackedLstm(const float* w_ih, const float* w_hh, const float* b_ih, const float* b_hh, int in,
             int units, Precision precision = Precision::kFp32);

  static bool int16Supported();
  int units() const { return units_; }
  Precision precision() const { return int16_ ? Precision::kInt16 : Precision::kFp32; }

  // x: [in, rows * steps] column-major, column r * steps + t (time-major rows). Writes, when
  // not null, the last step's hidden state to final_h [units, rows] (column-major) and every
  // step's to sequence[(r * steps + t) * units + j]. Uses the input-projection
  // scratch buffer.
  void run(const float* x, int rows, int steps, float* final_h, float* sequence) const;

 private:
  // Rows of the first `units_` values of h ([rows][stride]) to dst, rows dst_stride apart.
  void copyHidden(const float* h, int stride, int rows, float* dst, std::size_t dst_stride) const;
  void packInt16(const float* w_hh);
  void runInt16(const float* x, int rows, int steps, float* final_h, float* sequence) const;

  int in_, units_;
  bool int16_;
  int lanes_, groups_, padded_;  // padded_ = 4 gates * groups * lanes
  std::vector<float> w_;         // [group][k][gate][lane]: W_hh's u columns (FP32), then W_ih's
  std::vector<float> bias_;      // [padded], packed gate order
  // The int16 form: w_hh_q_[group][k pair][gate][lane][2], scales per packed row; h's scale.
  std::vector<std::int16_t> w_hh_q_;
  std::vector<float> row_scale_;
  float h_scale_ = 1;
};

}  // namespace regolith::classifier::native
