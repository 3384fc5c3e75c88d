#pragma once
// LibTorch-free inference for the recurrent and convolutional models of the paper (cnn, lstm,
// cnn-lstm with `none` or `mc-dropout`): the same numbers as the LibTorch modules (tested to
// 1e-5) several times faster for the M-pass case, because
//  - layers before the first dropout run once per window, not once per pass;
//  - convolutions are one matrix product per layer over all windows and passes, reading the
//    patches in place from a time-major buffer (no im2col copy); layers with long kernels
//    run as overlap-save blocks in a DFT basis instead, about 3x fewer multiply-adds;
//  - an LSTM's input projections for all steps are one matrix product, leaving a tight
//    recurrent loop of small products and vectorised gates.
// The kernels are compiled for the build machine's vector unit (see classifier/CMakeLists.txt).

#include <cstdint>
#include <map>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/ModelSpec.h"

namespace regolith::classifier {

struct NamedTensor {
  std::vector<std::int64_t> shape;
  std::vector<float> values;  // row-major
};
// Parameters and buffers of one network, named as the LibTorch module names them
// ("conv0.weight", "bn0.running_var", "lstm0.weight_ih_l0", "head.bias", ...).
using NamedTensors = std::map<std::string, NamedTensor>;

// How a convolution layer is computed: the direct product, or overlap-save blocks in a DFT
// basis (fewer multiply-adds for long kernels); kAuto picks by the layer's shape.
enum class ConvAlgorithm { kAuto, kDirect, kBlockTransform };

// The arithmetic of the heaviest products, every conv layer's (the direct product, or the
// block transform's point products) and the LSTM's recurrent one: FP32, or 16-bit integers
// with FP32 scales (two multiply-adds per instruction where FP32 has one; 13-15 bits kept per
// operand, so the probabilities stay within a few 1e-3 of FP32's). Where the build's vector
// unit has no 16-bit multiply-add, int16 runs as FP32 (precision() tells).
// kBf16: the direct conv products with BF16 operands and FP32 sums (AVX-512 BF16; 8-bit
// mantissas in, no scales to choose), the block transform and the LSTM in FP32; without
// AVX-512 BF16 it runs as FP32.
enum class InferencePrecision { kFp32, kInt16, kBf16 };

struct FastOptions {
  ConvAlgorithm conv = ConvAlgorithm::kAuto;
  InferencePrecision precision = InferencePrecision::kFp32;
};

class FastNetwork {
 public:
  static bool supports(const ModelSpec& spec);
  // InvalidArgument when a tensor is missing or has the wrong shape.
  static absl::StatusOr<FastNetwork> create(const ModelSpec& spec, int channels, int window_samples,
                                            int classes, const NamedTensors& weights,
                                            const FastOptions& options = {});
  FastNetwork(FastNetwork&&) noexcept;
  FastNetwork& operator=(FastNetwork&&) noexcept;
  ~FastNetwork();

  // windows: [count, channels, window] normalised. Writes the tempered softmax of every pass,
  // laid out [passes, count, classes]. Dropout masks come from `rng_state` (advanced), with
  // drop probabilities quantised to 1/65536. Single-threaded; safe to call concurrently.
  void predict(const float* windows, int count, int passes, std::uint64_t& rng_state,
               float* pass_probabilities) const;

  // The head's input of one pass per window, written [count][featureCount()] in the LibTorch
  // modules' order (TerrainClassifier::features: the time average, the flattened [channel][step]
  // or the last hidden state). Deterministic where the network has no dropout at inference:
  // build it with uq_method "none" for the novelty model's features. Safe to call concurrently.
  void features(const float* windows, int count, float* out) const;
  int featureCount() const;

  // Per conv layer, the block length of its transform, or 0 where it runs the direct product.
  std::vector<int> transformBlocks() const;
  // The precision the products actually run in.
  InferencePrecision precision() const;

 private:
  struct Impl;
  explicit FastNetwork(std::unique_ptr<Impl> impl);
  std::unique_ptr<Impl> impl_;
};

}  // namespace regolith::classifier
