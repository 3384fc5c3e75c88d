#pragma once
// Leakage-free train / validation / test split: each recording is cut into contiguous blocks,
// blocks are assigned to parts (stratified by the block's majority label, seeded), and windows
// are generated inside blocks only, so overlapping windows never straddle two parts.

#include <cstdint>
#include <vector>

#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {

struct SplitOptions {
  double block_seconds = 20.0;
  double test_fraction = 0.3;        // of all blocks (paper: 70 / 30)
  double validation_fraction = 0.2;  // of the training blocks (paper: 80 / 20)
  std::uint64_t seed = 1;
};

struct SplitWindows {
  std::vector<WindowRef> train;
  std::vector<WindowRef> validation;
  std::vector<WindowRef> test;
  std::size_t dropped_mixed = 0;
};

SplitWindows splitByBlocks(const std::vector<Recording>& recordings, double rate_hz,
                           const WindowSpec& spec, const SplitOptions& options);

}  // namespace regolith::classifier
