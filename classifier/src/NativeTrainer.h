#pragma once
// Training of the paper's network families without LibTorch's autograd: cnn, lstm and cnn-lstm
// on raw samples, trained with dropout (uq none or mc-dropout; ensemble members of either).
// One step is the forward pass, the backward pass written out by hand, class-weighted
// cross-entropy, global-norm gradient clipping and Adam (LibTorch's formula), over buffers kept
// between steps; it updates the LibTorch modules' parameters and batch-norm statistics in place,
// so everything else (validation, early stopping, saving, the fast path) reads the modules as
// before. The mathematics is the modules' (the gradients are checked against autograd in
// tests/classifier/NativeTrainingTest.cpp); the dropout masks are drawn from a stream of its
// own, so a run differs from a LibTorch-trained one by its random draws only.
//
// Why: a LibTorch step for these small networks spends more time in dispatch, autograd
// bookkeeping and fresh allocations than in arithmetic. Here each conv layer's three products
// (forward, weight gradient, input gradient) are one matrix product each over the whole batch,
// reading the patches in place from a time-major buffer, and an LSTM's input projections and
// their gradients are one product each over all steps.
//
// Natively compiled kernels behind this interface; nothing Eigen or LibTorch crosses it.

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/ModelSpec.h"

namespace regolith::classifier {

// A tensor the trainer reads and updates in place (a LibTorch module's parameter or buffer):
// contiguous FP32, row-major, named as the modules name them ("conv0.weight",
// "bn0.running_var", "lstm0.weight_hh_l0", "head.bias", ...).
struct LiveTensor {
  float* data = nullptr;
  std::vector<std::int64_t> shape;
};
using LiveTensors = std::map<std::string, LiveTensor>;

struct NativeTrainingSetup {
  std::vector<float> class_weights;  // per class (the loss's weights); empty: unweighted
  double gradient_clip = 0;          // max global L2 norm of the gradient; 0: off
  std::uint64_t seed = 1;            // the dropout masks' stream
  bool dropout = true;               // false: no dropout (deterministic; the gradient checks)
  // The conv layers' three products (forward, weight and input gradients) with BF16 operands
  // and FP32 sums (Bf16Product.h); needs bf16Supported().
  bool bf16_products = false;
};

class NativeTrainer {
 public:
  // Whether a network of this spec (an ensemble member's own: memberSpec) trains here.
  static bool supports(const ModelSpec& spec);
  // Whether this build's vector unit has the BF16 dot product (AVX-512 BF16).
  static bool bf16Supported();
  // InvalidArgument when a tensor is missing or has the wrong shape, or the spec is not
  // supported. The tensors must outlive the trainer.
  static absl::StatusOr<NativeTrainer> create(const ModelSpec& spec, int channels, int window,
                                              int classes, const LiveTensors& tensors,
                                              const NativeTrainingSetup& setup);
  NativeTrainer(NativeTrainer&&) noexcept;
  NativeTrainer& operator=(NativeTrainer&&) noexcept;
  ~NativeTrainer();

  // The loss of a batch of `count` >= 2 windows [count, channels, window] (the modules' layout)
  // with labels in [0, classes), and its gradient with respect to every parameter; the
  // batch-norm running statistics advance as the modules' do in training mode.
  double computeGradients(const float* windows, const std::int64_t* labels, int count);
  // After computeGradients: the named parameter's gradient, laid out as the parameter.
  const std::vector<float>& gradient(const std::string& name) const;
  // computeGradients, then clipping and one Adam step (betas 0.9 / 0.999, eps 1e-8) at
  // `learning_rate`. Returns the batch's loss.
  double step(const float* windows, const std::int64_t* labels, int count, double learning_rate);

 private:
  struct Impl;
  explicit NativeTrainer(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace regolith::classifier
