#include "regolith/classifier/Split.h"

#include <algorithm>
#include <cmath>
#include <iterator>
#include <map>
#include <random>

#include "absl/strings/str_cat.h"

namespace regolith::classifier {
namespace {

struct Block {
  std::size_t recording;
  Eigen::Index begin, end;
};

struct Unit {
  std::vector<Block> blocks;
  std::map<std::int32_t, Eigen::Index> label_samples;

  std::int32_t majority() const {
    std::int32_t best = telemetry::kUnlabelled;
    Eigen::Index n = -1;
    for (const auto& [label, count] : label_samples) {
      if (count > n) best = label, n = count;
    }
    return best;
  }
};

void countLabels(const telemetry::Recording& rec, const Block& b, Unit& unit) {
  for (Eigen::Index i = b.begin; i < b.end; ++i) {
    ++unit.label_samples[rec.labels.empty() ? telemetry::kUnlabelled : rec.labels[i]];
  }
}

}  // namespace

absl::StatusOr<SplitBy> splitByFromName(const std::string& name) {
  if (name == "blocks") return SplitBy::kBlocks;
  if (name == "recording") return SplitBy::kRecording;
  return absl::InvalidArgumentError(
      absl::StrCat("split-by '", name, "' is not blocks or recording"));
}

std::string splitByName(SplitBy by) { return by == SplitBy::kBlocks ? "blocks" : "recording"; }

absl::StatusOr<SplitPart> splitPartFromName(const std::string& name) {
  for (std::size_t k = 0; k < std::size(kSplitParts); ++k) {
    if (name == kSplitParts[k]) return static_cast<SplitPart>(k);
  }
  return absl::InvalidArgumentError(
      absl::StrCat("part '", name, "' is not train, validation or test"));
}

std::string splitPartName(SplitPart part) { return kSplitParts[static_cast<std::size_t>(part)]; }

SplitWindows splitWindows(const std::vector<telemetry::Recording>& recordings, double rate_hz,
                          const telemetry::WindowSpec& spec, const SplitOptions& options) {
  const auto block_samples = std::max<Eigen::Index>(
      spec.span(), static_cast<Eigen::Index>(std::llround(options.block_seconds * rate_hz)));
  // Units: one per block, or one per source log (its segments and blocks together).
  std::vector<Unit> units;
  std::map<std::string, std::size_t> unit_of_source;
  for (std::size_t r = 0; r < recordings.size(); ++r) {
    const auto& rec = recordings[r];
    const std::string& source = rec.log();
    for (Eigen::Index b = 0; b < rec.sampleCount(); b += block_samples) {
      const Block block{r, b, std::min(rec.sampleCount(), b + block_samples)};
      std::size_t u;
      if (options.by == SplitBy::kRecording) {
        auto [it, fresh] = unit_of_source.emplace(source, units.size());
        if (fresh) units.emplace_back();
        u = it->second;
      } else {
        u = units.size();
        units.emplace_back();
      }
      units[u].blocks.push_back(block);
      countLabels(rec, block, units[u]);
    }
  }
  std::map<std::int32_t, std::vector<std::size_t>> strata;
  for (std::size_t u = 0; u < units.size(); ++u) strata[units[u].majority()].push_back(u);

  std::mt19937_64 rng(options.seed);
  SplitWindows out;
  const auto add = [&](std::vector<WindowRef>& part, std::size_t u) {
    for (const auto& b : units[u].blocks) {
      auto w = slidingWindows(recordings[b.recording], b.recording, spec, b.begin, b.end,
                              &out.dropped_mixed);
      for (auto& ref : w) ref.unit = static_cast<std::int32_t>(u);
      part.insert(part.end(), w.begin(), w.end());
    }
  };
  for (auto& [label, members] : strata) {
    std::shuffle(members.begin(), members.end(), rng);
    const std::size_t n = members.size();
    std::vector<std::size_t> rest;
    if (options.folds > 1) {
      for (std::size_t i = 0; i < n; ++i) {
        if (static_cast<int>(i % static_cast<std::size_t>(options.folds)) == options.fold) {
          add(out.test, members[i]);
        } else {
          rest.push_back(members[i]);
        }
      }
    } else {
      const auto n_test =
          static_cast<std::size_t>(std::llround(options.test_fraction * static_cast<double>(n)));
      for (std::size_t i = 0; i < n; ++i) {
        if (i < n_test) {
          add(out.test, members[i]);
        } else {
          rest.push_back(members[i]);
        }
      }
    }
    const auto n_val = static_cast<std::size_t>(
        std::llround(options.validation_fraction * static_cast<double>(rest.size())));
    for (std::size_t i = 0; i < rest.size(); ++i)
      add(i < n_val ? out.validation : out.train, rest[i]);
  }
  return out;
}

}  // namespace regolith::classifier
