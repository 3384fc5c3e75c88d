#pragma once
// The `novelty:` section of bundle.yaml and the signal files beside it (classifier-internal:
// ModelBundle reads and writes it).

#include <yaml-cpp/yaml.h>

#include <string>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/classifier/Novelty.h"

namespace regolith::classifier {

inline constexpr const char* kDensityFile = "density.txt";
inline constexpr const char* kFeatureDensityFile = "feature_density.txt";
inline constexpr const char* kWaveformFile = "waveform_model.txt";

// Quantiles ascending and finite, a positive threshold, each signal's file inside `directory`
// (the bundle) and of the model's window shape, `classes` per-class waveform lists.
// InvalidArgument naming `yaml_path` and the key; the files' own errors name the file.
absl::StatusOr<NoveltyModel> readNovelty(const YAML::Node& node, const std::string& directory,
                                         const std::string& yaml_path, int channels, int samples,
                                         int classes);
// Emits the section into the open map `y` and writes the signal files into `directory`.
absl::Status writeNovelty(YAML::Emitter& y, const NoveltyModel& n, const std::string& directory);

}  // namespace regolith::classifier
