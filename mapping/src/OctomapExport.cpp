// OctoMap exports: the map as a coloured octree (.ot) for 3-D viewers.
#include <cpl_string.h>
#include <gdal_priv.h>
#include <octomap/ColorOcTree.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>

#include "GdalSupport.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {

absl::Status writeOctomap(const std::string& path, const MapSnapshot& snapshot,
                          const Region& region, OctreeColouring colouring) {
  float max_cost = 1e-6f;
  for (const auto& c : snapshot.catalogue().classes())
    max_cost = std::max(max_cost, static_cast<float>(c.cost));
  auto range = cellsIn(snapshot.geometry(), region);
  if (!range.ok()) return range.status();
  octomap::ColorOcTree tree(snapshot.geometry().resolution_m);
  const CellRange& cr = *range;
  const Layer elevation = snapshot.layer({LayerKind::kElevation}, cr);
  for (int r = 0; r < cr.rows; ++r) {
    for (int c = 0; c < cr.columns; ++c) {
      const Index i{cr.row0 + r, cr.column0 + c};
      if (!snapshot.observed(i)) continue;
      const Position p = snapshot.geometry().centreOf(i);
      const octomap::point3d point(static_cast<float>(p.x()), static_cast<float>(p.y()),
                                   elevation(r, c));
      tree.updateNode(point, true);
      const auto colour = colouring == OctreeColouring::kClass
                              ? classColour(snapshot.argmax(i))
                              : ramp(snapshot.expectedCost(i) / max_cost);
      tree.setNodeColor(point.x(), point.y(), point.z(), colour[0], colour[1], colour[2]);
    }
  }
  // ColorOcTree::updateInnerOccupancy dereferences the root: an empty tree must not get there.
  if (tree.size() == 0) return noObservedCells(region);
  tree.updateInnerOccupancy();
  if (!tree.write(path))
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write octree"));
  return absl::OkStatus();
}

}  // namespace regolith::mapping
