#pragma once
// The native trainer's layers (NativeTrainer.h), each with its forward pass in training mode
// and its backward pass. Activations are time-major per window: [window][step][channel],
// channel fastest, the layout in which a convolution's patches lie in place.
// Natively compiled: include only from natively compiled files.

#include <cstdint>
#include <vector>

#include "Bf16Product.h"
#include "NativeEigen.h"

namespace regolith::classifier::native {

// A parameter: its live values (a LibTorch tensor's storage) and what training keeps for it.
struct Parameter {
  float* value = nullptr;
  std::size_t size = 0;
  std::vector<float> gradient, first_moment, second_moment;  // Adam's m and v
  void bind(float* data, std::size_t count) {
    value = data, size = count;
    gradient.assign(count, 0.f), first_moment.assign(count, 0.f), second_moment.assign(count, 0.f);
  }
};

// Inverted-dropout multipliers (0 or 1/(1-p)) for `count` elements, drawn from `state`.
void drawDropout(float* multipliers, std::size_t count, float p, std::uint64_t& state);

// Conv1d ("same" padding, left (k-1)/2) -> [dropout] -> BatchNorm (batch statistics) -> ReLU ->
// max-pool -> [dropout], as TorchClassifier's blocks in training mode.
class ConvBlockTrainer {
 public:
  struct Shape {
    int in = 0, out = 0, kernel = 1, length = 0, pool = 1;
    bool drop_after_conv = false, drop_after_block = false;
    float p = 0;
    bool bf16 = false;  // the three products with BF16 operands (Bf16Product.h)
  };
  // Parameters: weight [out, in, kernel], bias, BatchNorm's weight and bias [out]; the running
  // statistics are updated in place (momentum 0.1, unbiased variance, as LibTorch).
  ConvBlockTrainer(const Shape& shape, Parameter* weight, Parameter* bias, Parameter* gamma,
                   Parameter* beta, float* running_mean, float* running_var);

  int outLength() const { return out_length_; }
  int outChannels() const { return s_.out; }
  // x: [windows][length][in]. Returns the block's output [windows][outLength()][out], valid
  // until the next forward. `rng` feeds the dropout masks (none when `dropout` is false).
  const float* forward(const float* x, int windows, bool dropout, std::uint64_t& rng);
  // d_out: the loss's gradient w.r.t. the last forward's output. Accumulates nothing: sets the
  // parameters' gradients, and writes d_x [windows][length][in] when it is not null.
  void backward(const float* d_out, float* d_x);

 private:
  int padded() const { return s_.length + s_.kernel - 1; }
  int columns() const { return windows_ * padded() - s_.kernel + 1; }
  void normaliseAndPool(bool dropout, std::uint64_t& rng);
  void normalisationGradient(const float* d_out);
  void weightGradientBf16();
  void inputGradientBf16(float* d_padded);

  Shape s_;
  int left_, out_length_, windows_ = 0;
  Parameter *weight_, *bias_, *gamma_, *beta_;
  float *running_mean_, *running_var_;
  std::vector<float> input_;       // [windows][padded][in], zero-padded
  std::vector<float> normalised_;  // x-hat per output column [columns][out]
  std::vector<float> conv_mask_, block_mask_;
  std::vector<float> winner_;  // per pooled element: offset in its pool, -1: no gradient
  std::vector<float> inv_std_;
  std::vector<float> output_;
  std::vector<float> grad_z_;  // [kernel - 1 zeros][columns][kernel - 1 zeros] x out
  RowMatrix packed_;           // scratch for the weight in product order
  // The BF16 products' operands: the input, its rows interleaved in pairs from an even and an
  // odd start (the weight gradient's B), the framed output gradient, and the packed A.
  std::vector<std::uint16_t> input_bf16_, pairs_even_, pairs_odd_, grad_z_bf16_;
  Bf16Matrix a_;
  std::vector<float> weight_slice_;
};

// One LSTM layer (LibTorch's gates i, f, g, o; h0 = c0 = 0) over step-major sequences: column
// t * windows + n of an [features, steps * windows] column-major matrix is window n's step t.
class LstmTrainer {
 public:
  LstmTrainer(int in, int units, Parameter* w_ih, Parameter* w_hh, Parameter* b_ih,
              Parameter* b_hh);
  int units() const { return units_; }
  // x: [in, steps * windows]. Returns every step's hidden state [units, steps * windows].
  const float* forward(const float* x, int windows, int steps);
  // d_h: the loss's gradient w.r.t. every step's hidden state; sets the parameters' gradients
  // and writes d_x [in, steps * windows] when it is not null.
  void backward(const float* d_h, float* d_x);

 private:
  int in_, units_, windows_ = 0, steps_ = 0;
  Parameter *w_ih_, *w_hh_, *b_ih_, *b_hh_;
  const float* x_ = nullptr;
  Eigen::MatrixXf gates_;  // activated i, f, g, o per column [4 units, steps * windows]
  Eigen::MatrixXf cells_, hidden_;
  Eigen::MatrixXf grad_gates_;
};

}  // namespace regolith::classifier::native
