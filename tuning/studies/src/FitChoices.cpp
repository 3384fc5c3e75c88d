#include "FitChoices.h"

#include <algorithm>
#include <cmath>
#include <numeric>
#include <string>
#include <utility>

#include "regolith/tuning/TrainingStudy.h"

namespace regolith::tuning {

// The paper's cnn space plus the layout choices the defaults study compared: the head, the
// dropout placement, and the front end (the spectrogram where its frame fits the window; for
// an ensemble also the mixture of raw members and a raw+spectrogram one, which the defaults
// study found close to the defaults across its settings and ahead on Vulpi's blocks: whether
// it pays on a new robot's logs is for the validation loss to say), and the level offsets
// measured per channel (kLevelOffsetChoices: they pay on new drives and cost splits by blocks,
// and the validation part is split as the test part is).
absl::StatusOr<SearchSpace> fitSpace(const FitJob& c) {
  auto space = SearchSpace::paperSpace("cnn");
  if (!space.ok()) return space.status();
  std::vector<std::string> front_ends = {"raw"};
  const int window = c.train.windows.window_samples;
  classifier::ModelSpec spectrogram = c.train.model;
  spectrogram.front_end = "spectrogram";
  spectrogram.member_front_ends.clear();
  if (classifier::validateModelSpec(spectrogram, 1, window, 2).ok()) {
    front_ends.push_back("spectrogram");
  }
  classifier::ModelSpec mixed = c.train.model;
  Config mixture;
  mixture.categories["front_end"] = kMixedFrontEnds;
  classifier::TrainOptions unused;
  applyConfig(mixture, mixed, unused);
  if (!mixed.member_front_ends.empty() && classifier::validateModelSpec(mixed, 1, window, 2).ok()) {
    front_ends.push_back(kMixedFrontEnds);
  }
  for (const auto& [name, choices] :
       {std::pair<const char*, std::vector<std::string>>{"head", {"gap", "flatten"}},
        {"dropout_at", {"block", "conv"}},
        {"front_end", front_ends},
        {"level_offsets", {std::begin(kLevelOffsetChoices), std::end(kLevelOffsetChoices)}}}) {
    Parameter p;
    p.name = name;
    p.type = ParameterType::kCategorical;
    p.choices = choices;
    if (auto s = space->add(p); !s.ok()) return s;
  }
  return space;
}

double meanBestEpoch(double best_epoch, const std::vector<int>& member_best_epochs) {
  if (member_best_epochs.empty()) return best_epoch;
  return std::accumulate(member_best_epochs.begin(), member_best_epochs.end(), 0.0) /
         static_cast<double>(member_best_epochs.size());
}

double retrainSeconds(double run_seconds, double run_epochs, double best_epochs, double parts) {
  return run_seconds / std::max(1e-9, run_epochs) * best_epochs * parts;
}

double retrainSeconds(const RunRecord& r, double parts) {
  return retrainSeconds(r.seconds, r.budget,
                        meanBestEpoch(r.metrics.value("best_epoch", r.budget),
                                      r.metrics.value("member_best_epochs", std::vector<int>{})),
                        parts);
}

std::optional<std::size_t> runToRetrain(const std::vector<RunRecord>& runs, double max_budget,
                                        double bar_loss, double parts, double seconds_left) {
  std::optional<std::size_t> best;
  for (std::size_t i = 0; i < runs.size(); ++i) {
    const RunRecord& r = runs[i];
    if (r.failed || std::abs(r.budget - max_budget) > 1e-9 || !(r.loss < bar_loss)) continue;
    if (!r.metrics.contains("temperature") || !r.metrics.contains("validation_entropy_nats"))
      continue;
    if (retrainSeconds(r, parts) > seconds_left) continue;
    if (!best || r.loss < runs[*best].loss) best = i;
  }
  return best;
}

}  // namespace regolith::tuning
