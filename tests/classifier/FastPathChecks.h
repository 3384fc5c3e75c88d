#pragma once
// Checks shared by the fast-path tests: the fast path against the LibTorch modules.
#include <gtest/gtest.h>

#include "regolith/classifier/TerrainClassifier.h"

namespace regolith::classifier {

// With dropout on, the masks differ between the two paths, so the comparison is statistical
// (use a few hundred passes): every window's passes spread, about as far and around the same
// mean as LibTorch's.
inline void expectPassesSpreadLikeLibTorch(TerrainClassifier& model, const WindowBatch& test) {
  model.setFastInference(true);
  auto fast = model.predict(test);
  model.setFastInference(false);
  auto slow = model.predict(test);
  ASSERT_TRUE(fast.ok() && slow.ok());
  for (int i = 0; i < test.count; ++i) {
    EXPECT_GT(fast->pass_spread[i], 0);
    EXPECT_NEAR(fast->pass_spread[i], slow->pass_spread[i], 0.35f * slow->pass_spread[i] + 1e-3f);
    EXPECT_NEAR(fast->mean_probabilities(i, 0), slow->mean_probabilities(i, 0), 0.03f);
  }
}

}  // namespace regolith::classifier
