#include "regolith/classifier/Split.h"

#include <algorithm>
#include <cmath>
#include <map>
#include <random>

namespace regolith::classifier {
namespace {

struct Block {
  std::size_t recording;
  Eigen::Index begin, end;
};

std::int32_t majorityLabel(const Recording& rec, Eigen::Index begin, Eigen::Index end) {
  std::map<std::int32_t, Eigen::Index> counts;
  for (Eigen::Index i = begin; i < end; ++i)
    ++counts[rec.labels.empty() ? kUnlabelled : rec.labels[i]];
  std::int32_t best = kUnlabelled;
  Eigen::Index best_count = -1;
  for (const auto& [label, count] : counts) {
    if (count > best_count) best = label, best_count = count;
  }
  return best;
}

}  // namespace

SplitWindows splitByBlocks(const std::vector<Recording>& recordings, double rate_hz,
                           const WindowSpec& spec, const SplitOptions& options) {
  const auto block_samples = std::max<Eigen::Index>(
      spec.window_samples,
      static_cast<Eigen::Index>(std::llround(options.block_seconds * rate_hz)));
  // Strata: blocks grouped by majority label, each group shuffled with the seed.
  std::map<std::int32_t, std::vector<Block>> strata;
  for (std::size_t r = 0; r < recordings.size(); ++r) {
    const auto n = recordings[r].sampleCount();
    for (Eigen::Index b = 0; b < n; b += block_samples) {
      const Eigen::Index e = std::min(n, b + block_samples);
      strata[majorityLabel(recordings[r], b, e)].push_back({r, b, e});
    }
  }
  std::mt19937_64 rng(options.seed);
  SplitWindows out;
  for (auto& [label, blocks] : strata) {
    std::shuffle(blocks.begin(), blocks.end(), rng);
    const auto n = blocks.size();
    const auto n_test = static_cast<std::size_t>(std::llround(options.test_fraction * n));
    const auto n_val =
        static_cast<std::size_t>(std::llround(options.validation_fraction * (n - n_test)));
    for (std::size_t i = 0; i < n; ++i) {
      auto& part = i < n_test ? out.test : (i < n_test + n_val ? out.validation : out.train);
      const auto& b = blocks[i];
      auto windows = slidingWindows(recordings[b.recording], b.recording, spec, b.begin, b.end,
                                    &out.dropped_mixed);
      part.insert(part.end(), windows.begin(), windows.end());
    }
  }
  return out;
}

}  // namespace regolith::classifier
