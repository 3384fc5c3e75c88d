#include "NativeEigen.h"

#include <array>
#include <cstdlib>
#include <memory>
#include <new>

namespace regolith::classifier::native {

// 64-byte aligned, so that Eigen's vectorised loops over a buffer split the same way in every
// process: an address that varied modulo 32 changed where reductions peel, and with it the
// last bits of the sums (outcomes must not depend on which process or thread ran a model).
float* scratch(Buffer buffer, std::size_t floats) {
  struct Aligned {
    std::unique_ptr<float[], void (*)(void*)> data{nullptr, std::free};
    std::size_t size = 0;
  };
  thread_local std::array<Aligned, static_cast<std::size_t>(Buffer::kCount)> buffers;
  auto& b = buffers[static_cast<std::size_t>(buffer)];
  if (b.size < floats) {
    const std::size_t bytes = (floats * sizeof(float) + 63) / 64 * 64;
    b.data.reset(static_cast<float*>(std::aligned_alloc(64, bytes)));
    if (!b.data) throw std::bad_alloc();
    b.size = floats;
  }
  return b.data.get();
}

}  // namespace regolith::classifier::native
