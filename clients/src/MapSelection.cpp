#include "regolith/clients/MapSelection.h"

#include <cmath>
#include <utility>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"
#include "regolith/api/Conversions.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::clients {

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
    for (const auto& [known, layer] : api::namedLayers()) {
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
  for (const auto& [name, layer] : api::namedLayers()) names.push_back(name);
  return absl::StrJoin(names, ", ");
}

}  // namespace regolith::clients
