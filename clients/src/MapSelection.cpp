#include "regolith/clients/MapSelection.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::clients {
namespace {

// The API's layers under the names the map gives their bands.
const std::vector<std::pair<std::string, v1::MapLayer>>& layerTable() {
  using mapping::LayerKind;
  static const std::vector<std::pair<std::string, v1::MapLayer>> table = [] {
    std::vector<std::pair<std::string, v1::MapLayer>> t;
    for (const auto& [kind, layer] : std::vector<std::pair<LayerKind, v1::MapLayer>>{
             {LayerKind::kCost, v1::MAP_LAYER_COST},
             {LayerKind::kRiskCost, v1::MAP_LAYER_RISK_COST},
             {LayerKind::kEntropy, v1::MAP_LAYER_ENTROPY},
             {LayerKind::kEpistemic, v1::MAP_LAYER_EPISTEMIC},
             {LayerKind::kObservationCount, v1::MAP_LAYER_OBSERVATION_COUNT},
             {LayerKind::kArgmaxClass, v1::MAP_LAYER_ARGMAX_CLASS},
             {LayerKind::kElevation, v1::MAP_LAYER_ELEVATION},
             {LayerKind::kClassifierEntropy, v1::MAP_LAYER_CLASSIFIER_ENTROPY},
             {LayerKind::kMutualInformation, v1::MAP_LAYER_MUTUAL_INFORMATION},
             {LayerKind::kLastUpdate, v1::MAP_LAYER_LAST_UPDATE},
             {LayerKind::kNovelty, v1::MAP_LAYER_NOVELTY},
             {LayerKind::kClassProbability, v1::MAP_LAYER_CLASS_PROBABILITY}}) {
      t.emplace_back(mapping::layerKindName(kind), layer);
    }
    return t;
  }();
  return table;
}

}  // namespace

absl::StatusOr<v1::Region> regionFromValues(const std::vector<double>& values) {
  v1::Region region;
  if (values.empty()) return region;
  if (values.size() != 4) {
    return absl::InvalidArgumentError(absl::StrCat(
        "--region takes MIN_X,MIN_Y,MAX_X,MAX_Y in map metres, got ", values.size(), " values"));
  }
  for (double v : values) {
    if (!std::isfinite(v)) return absl::InvalidArgumentError("--region: values must be finite");
  }
  if (!(values[0] < values[2]) || !(values[1] < values[3])) {
    return absl::InvalidArgumentError(absl::StrCat("--region: min must be below max (x ", values[0],
                                                   "..", values[2], ", y ", values[1], "..",
                                                   values[3], ")"));
  }
  region.set_min_x_m(values[0]);
  region.set_min_y_m(values[1]);
  region.set_max_x_m(values[2]);
  region.set_max_y_m(values[3]);
  return region;
}

absl::StatusOr<std::vector<v1::MapLayer>> layersFromNames(const std::vector<std::string>& names) {
  std::vector<v1::MapLayer> out;
  for (const auto& name : names) {
    bool found = false;
    for (const auto& [known, layer] : layerTable()) {
      if (name == known) out.push_back(layer), found = true;
    }
    if (!found) {
      return absl::InvalidArgumentError(
          absl::StrCat("--layers: unknown layer '", name, "'; one of ", layerNames()));
    }
  }
  return out;
}

std::string layerNames() {
  std::vector<std::string> names;
  for (const auto& [name, layer] : layerTable()) names.push_back(name);
  return absl::StrJoin(names, ", ");
}

}  // namespace regolith::clients
