#pragma once
// Leakage-free train / validation / test splits. Each recording is cut into contiguous blocks
// and windows are generated inside blocks only, so overlapping windows never straddle two
// parts. What is assigned to a part is a *unit*:
//  * SplitBy::kBlocks: every block is a unit (fast to fill every part, but blocks of one run
//    share conditions, so block splits overestimate accuracy on a new traverse);
//  * SplitBy::kRecording: all blocks of one source log form a unit (whole recordings held out).
// Units are stratified by their majority label and shuffled with the seed. With `folds` = K > 1
// the units of each class are dealt round-robin into K folds; fold `fold` is the test part and
// `validation_fraction` of the rest is validation.

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {

enum class SplitBy { kBlocks, kRecording };

struct SplitOptions {
  SplitBy by = SplitBy::kBlocks;
  double block_seconds = 20.0;
  double test_fraction = 0.3;        // of all units (paper: 70 / 30); ignored with folds
  double validation_fraction = 0.2;  // of the training units (paper: 80 / 20)
  int folds = 0;                     // K-fold cross-validation when > 1
  int fold = 0;                      // which fold is the test part, in [0, folds)
  std::uint64_t seed = 1;
};

// "blocks" or "recording"; InvalidArgument otherwise.
absl::StatusOr<SplitBy> splitByFromName(const std::string& name);
std::string splitByName(SplitBy by);

// The three parts of a split, as `regolith eval --part` names them.
enum class SplitPart { kTrain, kValidation, kTest };
// Their names, in SplitPart's order.
inline constexpr const char* kSplitParts[] = {"train", "validation", "test"};

// "train", "validation" or "test"; InvalidArgument otherwise.
absl::StatusOr<SplitPart> splitPartFromName(const std::string& name);
std::string splitPartName(SplitPart part);

struct SplitWindows {
  std::vector<WindowRef> train;
  std::vector<WindowRef> validation;
  std::vector<WindowRef> test;
  std::size_t dropped_mixed = 0;
};

SplitWindows splitWindows(const std::vector<telemetry::Recording>& recordings, double rate_hz,
                          const telemetry::WindowSpec& spec, const SplitOptions& options);

}  // namespace regolith::classifier
