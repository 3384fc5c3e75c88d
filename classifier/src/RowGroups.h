#pragma once
// How the int16 and BF16 product kernels (Int16Product.cpp, Bf16Product.cpp) split a matrix's
// row blocks into register tiles of at most 4 blocks.

#include <type_traits>

namespace regolith::classifier::native {

// Calls run(std::integral_constant<int, size>{}, first_block) for groups of at most 4 of
// `blocks` row blocks, as even as possible (5 blocks: 3 + 2, not 4 + 1), so that every tile's
// size is a compile-time constant.
template <typename Run>
void forEachRowGroup(int blocks, Run&& run) {
  constexpr int kMaxBlocks = 4;
  const int groups = (blocks + kMaxBlocks - 1) / kMaxBlocks;
  for (int g = 0, first = 0; g < groups; ++g) {
    const int size = (blocks - first + (groups - g) - 1) / (groups - g);
    switch (size) {
      case 4:
        run(std::integral_constant<int, 4>{}, first);
        break;
      case 3:
        run(std::integral_constant<int, 3>{}, first);
        break;
      case 2:
        run(std::integral_constant<int, 2>{}, first);
        break;
      default:
        run(std::integral_constant<int, 1>{}, first);
        break;
    }
    first += size;
  }
}

}  // namespace regolith::classifier::native
