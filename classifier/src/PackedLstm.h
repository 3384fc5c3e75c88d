#pragma once
// One LSTM layer (LibTorch's gate order i, f, g, o) packed for the vector unit: the recurrent
// weights are laid out so that one register tile holds all four gates of a group of units for
// a few rows, and the cell update (sigmoids, tanh, c and h) happens in registers right after
// the product, instead of a matrix product per step, a pass over the gates and a repack of
// the weights on every step. The input projections for all steps stay one matrix product.
// Natively compiled: include only from natively compiled files.

#include <vector>

#include "NativeEigen.h"

namespace regolith::classifier::native {

class PackedLstm {
 public:
  // LibTorch's tensors: w_ih [4u, in], w_hh [4u, u] row-major, biases [4u].
  PackedLstm(const float* w_ih, const float* w_hh, const float* b_ih, const float* b_hh, int in,
             int units);

  int units() const { return units_; }

  // x: [in, rows * steps] column-major, column r * steps + t (time-major rows). Writes, when
  // not null, the last step's hidden state to final_h [units, rows] (column-major) and every
  // step's to sequence[(r * steps + t) * units + j]. Uses the input-projection
  // scratch buffer.
  void run(const float* x, int rows, int steps, float* final_h, float* sequence) const;

 private:
  int in_, units_, groups_, padded_;  // padded_ = 4 gates * groups * lanes
  Eigen::MatrixXf w_ih_;              // [padded, in], rows in packed gate order
  std::vector<float> w_hh_;           // [group][k][gate][lane]
  std::vector<float> bias_;           // [padded], packed gate order
};

}  // namespace regolith::classifier::native
