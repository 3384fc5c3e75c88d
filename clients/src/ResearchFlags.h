#pragma once
// The flags the research commands share, registered on a CLI11 subcommand: windows and split
// (train, fit, tune, eval, data summary), the network (train), augmentation (train) and the
// novelty flag's operating point (train, fit, eval; the fleet's models load checks the same
// range).

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "regolith/classifier/Split.h"
#include "regolith/classifier/TerrainClassifier.h"
#include "regolith/telemetry/Windowing.h"

namespace regolith::clients {

// Window and step in seconds, resolved against the dataset's clock once the spec is known. The
// defaults are in seconds so that they fit a robot of any rate (README, "Choosing the
// defaults"); a window or step given in samples replaces its default.
struct WindowSeconds {
  double window_s = 2.0, step_s = 0.2;
  CLI::Option* window_samples = nullptr;
  CLI::Option* step_samples = nullptr;
  double window() const { return window_samples && window_samples->count() ? 0 : window_s; }
  double step() const { return step_samples && step_samples->count() ? 0 : step_s; }
};

// The spectrogram front end's frame and hop in seconds, resolved like WindowSeconds to the
// network's own samples (the dataset's rate over --subsample).
struct SpectrogramSeconds {
  double frame_s = 0.64, hop_s = 0.16;
};

// A flag's allowed values from the list the library checks them against (kFrontEnds, ...), so
// the two cannot drift apart.
template <std::size_t N>
CLI::IsMember oneOf(const char* const (&names)[N]) {
  return CLI::IsMember(std::vector<std::string>(std::begin(names), std::end(names)));
}

void addWindowFlags(CLI::App* app, telemetry::WindowSpec& w, WindowSeconds& seconds);
void addSplitFlags(CLI::App* app, classifier::SplitOptions& o, std::string& split_by);
// The network's architecture and uncertainty flags (train).
void addModelFlags(CLI::App* cmd, classifier::ModelSpec& model, SpectrogramSeconds& spectrogram);
// Which weights training keeps besides the best epoch: --best-epoch-window, --average-epochs,
// --precise-bn (train).
void addWeightChoiceFlags(CLI::App* cmd, classifier::TrainOptions& training);
// --augment, --augment-gain and --augment-noise (train).
void addAugmentFlags(CLI::App* cmd, classifier::TrainOptions& training);

// The novelty shares a user may set (NoveltyModel's settable range).
CLI::Range noveltyShares();
// --novelty-false-alarm (README, "Choosing the novelty flag's operating point").
CLI::Option* addNoveltyFlag(CLI::App* cmd, double& false_alarm,
                            const char* what =
                                "share of validation windows (known terrain) the novelty "
                                "threshold flags; new drives see more, so a smaller share trades "
                                "detection for fewer false alarms");

}  // namespace regolith::clients
