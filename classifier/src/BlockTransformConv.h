#pragma once
// A 1-D convolution with LibTorch's "same" padding, computed by overlap-save in a real DFT
// basis (the Toom-Cook / Winograd structure with roots of unity as points, so it stays as
// accurate as the direct sum in FP32). Each block of `block` outputs reads `block + kernel - 1`
// inputs (the span); a forward transform (the span's real DFT, plus one add per complex bin)
// maps them to P points, each point is one [out x in] matrix product over every block of every
// row, and an inverse transform (a few adds per bin, then the inverse real DFT) maps the P
// results back to the block's outputs. Products per output sample fall from out * in * kernel
// to about P / block * out * in, plus the two transforms (about 3.5x fewer for the paper's
// k = 11 layer). The three stages are plain matrix products.
// Natively compiled: include only from natively compiled files (NativeEigen.h first).

#include <vector>

#include "Int16Product.h"
#include "NativeEigen.h"

namespace regolith::classifier::native {

class BlockTransformConv {
 public:
  // The block length that minimises multiply-adds for this layer, or 0 when the direct
  // product is cheaper (the transform's small products run less efficiently, so it must win
  // by a margin).
  // `int16`: the products (direct, or the points') run in 16-bit integers, the transforms not.
  // `bf16_direct`: the direct product runs in BF16 (half the cost), the transform in FP32.
  static int chooseBlock(int in, int out, int kernel, int length, bool int16 = false,
                         bool bf16_direct = false);

  // weight: [out, in, kernel] as LibTorch stores it; block >= 1. `int16`: the points'
  // products in 16-bit integers (Int16Product.h), the transforms in FP32.
  BlockTransformConv(const float* weight, int in, int out, int kernel, int length, int block,
                     bool int16 = false);

  // x: `rows` time-major rows [length][in]; writes z[(r * length + t) * out + f] for filter
  // f, row r, output step t (no bias). Uses the patches, transformed and products buffers.
  void apply(const float* x, int rows, float* z) const;

  int block() const { return block_; }
  bool int16() const { return !point_weights_int16_.empty(); }

 private:
  int in_, out_, kernel_, length_, block_, span_, points_, blocks_;
  Eigen::MatrixXf forward_;  // [span, span]: a block's inputs -> its real DFT (points 0 .. span)
  Eigen::MatrixXf inverse_;  // [span, block]: the products, combined per bin -> the outputs
  std::vector<Eigen::MatrixXf> point_weights_;     // per point, [out, in]; empty in int16
  std::vector<Int16Weights> point_weights_int16_;  // the same, quantised; empty in FP32
};

}  // namespace regolith::classifier::native
