#pragma once
// Maps the mapping tests share: a Mars site frame and a 40 x 40 map at 0.5 m.
#include "regolith/mapping/TerrainMap.h"

namespace regolith::mapping::fixtures {

inline GeoFrame marsFrame() {
  return *GeoFrame::siteCentred("site", "IAU_2015:49900", 18.4447, 77.4508);
}

inline TerrainMap smallMap() {
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.5;
  g.rows = g.columns = 40;
  return TerrainMap(g, marsFrame(), ClassCatalogue::rockAndSand());
}

}  // namespace regolith::mapping::fixtures
