#pragma once
// Included first by the kernels compiled with the build machine's vector instructions
// (classifier/CMakeLists.txt): Eigen's namespace is renamed there so that its wider-vector
// template instantiations never merge, at link time, with those of the rest of the build
// (which may assume other alignment and instructions). Nothing Eigen crosses these files'
// interfaces.
#ifdef EIGEN_WORLD_VERSION
#error "NativeEigen.h must come before any Eigen header in a natively compiled file"
#endif
#define Eigen RegolithNativeEigen
#include <Eigen/Core>
#include <cstddef>

namespace regolith::classifier::native {
using RowMatrix = Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>;
using Strided = Eigen::Map<const Eigen::MatrixXf, 0, Eigen::OuterStride<>>;
using MatrixMap = Eigen::Map<Eigen::MatrixXf>;

// Buffers a thread keeps between forward passes, so that a warm pass allocates nothing:
// fresh pages (faults, zeroing, the heap growing and trimming) cost more than the arithmetic,
// about 40 % of the paper CNN's time before. A call must not read and write the same buffer.
enum class Buffer {
  kActivations0,
  kActivations1,
  kPadded,
  kConvolved,
  kFeatures,
  kStackedFeatures,
  kPatches,
  kTransformed,
  kProducts,
  kDropout,
  kQuantized,  // int16 operands (Int16Product.h), two per float
  kScales,     // their scales
  kCount
};
// At least `floats` floats, contents unspecified; valid until this thread's next call for the
// same buffer with a larger size.
float* scratch(Buffer buffer, std::size_t floats);
inline MatrixMap scratchMatrix(Buffer buffer, Eigen::Index rows, Eigen::Index cols) {
  return MatrixMap(scratch(buffer, static_cast<std::size_t>(rows * cols)), rows, cols);
}
}  // namespace regolith::classifier::native
