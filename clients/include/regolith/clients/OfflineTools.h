#pragma once
// The offline tools that are not training: simulate labelled logs, and summarise what a dataset
// spec yields. Training, evaluation and tuning are library pipelines (classifier/Training.h,
// classifier/Evaluation.h, tuning/TrainingStudy.h, tuning/Fit.h).

#include <nlohmann/json.hpp>
#include <ostream>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/Split.h"
#include "regolith/sim/Rover.h"
#include "regolith/sim/Site.h"
#include "regolith/telemetry/Windowing.h"

namespace regolith::clients {

struct SimulateOptions {
  std::string out_dir;
  int traverses = 6;
  int waypoints_per_traverse = 4;
  std::string prefix = "traverse";
  sim::SiteOptions site;
  sim::RoverOptions rover;
};

struct SimulateResult {
  std::vector<std::string> logs;  // labelled-csv files
  std::string ground_truth;       // GeoTIFF
  std::string tracks;             // GeoJSON of the driven tracks
  std::vector<std::string> class_names;
  std::size_t samples = 0;
};

// Writes <out>/site.tif (ground truth), <out>/tracks.geojson and <out>/tracks.gpkg (driven
// tracks, longitude and latitude on the site's body, its CRS declared),
// <out>/logs/<prefix>_NN.csv and <out>/logs/dataset.yaml.
absl::StatusOr<SimulateResult> simulate(const SimulateOptions& options, std::ostream& progress);

// What a dataset spec yields: recordings, rates, class balance, idle trimmed, windows per part.
absl::StatusOr<nlohmann::json> summariseDataset(const std::string& data, const std::string& root,
                                                const telemetry::WindowSpec& windows,
                                                const classifier::SplitOptions& split,
                                                std::ostream& out);

}  // namespace regolith::clients
