#pragma once
// The region and layers a ground-station command asks the server for (map get / map export).

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::clients {

// "--region MIN_X,MIN_Y,MAX_X,MAX_Y" in map metres (x east, y north); no values: the whole map.
// InvalidArgument for a count other than 4, a value that is not finite or min >= max.
absl::StatusOr<v1::Region> regionFromValues(const std::vector<double>& values);

// Layer names as exports name bands (mapping::layerKindName): cost, risk_cost, entropy,
// epistemic, observation_count, argmax_class, elevation, classifier_entropy,
// mutual_information, last_update_s, and probability (one band per class). InvalidArgument
// naming an unknown name and the choices.
absl::StatusOr<std::vector<v1::MapLayer>> layersFromNames(const std::vector<std::string>& names);

// Every name layersFromNames takes, comma-separated, for help texts.
std::string layerNames();

}  // namespace regolith::clients
