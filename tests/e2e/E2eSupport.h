#pragma once
// What every end-to-end suite needs: simulated training logs on a 60 m site, a small CNN + MC
// dropout bundle trained on them, and a mission traverse across the same site.

#include <filesystem>
#include <string>

#include "absl/status/statusor.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::e2e {

// A fresh working folder under the temp directory, named after the suite and this process.
std::filesystem::path freshDir(const std::string& suite);

// Simulates `traverses` logs into <dir>/train and trains a bundle into `bundle_dir`
// (filters 8/8, kernels 8/5, pool 4, fused inputs, window 400, step 100).
absl::Status trainSmallModel(const std::filesystem::path& dir, const std::string& bundle_dir,
                             int traverses = 2, int epochs = 1);

// The mission: (-20, -20) -> (20, -15) -> (15, 20) on the same simulated site.
telemetry::Recording missionLog();

}  // namespace regolith::e2e
