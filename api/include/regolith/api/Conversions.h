#pragma once
// Conversions between the core types and the v1 API, shared by the server and the clients so
// both speak the same shape. Each enum has one table, read in both directions.

#include <cstdint>
#include <map>
#include <optional>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/GeoFrame.h"
#include "regolith/mapping/SnapshotLibrary.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::api {

// Waypoints (map metres and geographic), the route report, planner and map version.
void routeToProto(const planner::Route& route, const mapping::GeoFrame& frame,
                  std::uint64_t map_version, v1::PlanPathResponse* response);

// The request's region; all zero means the whole grid.
absl::StatusOr<mapping::Region> regionOf(const v1::Region& region,
                                         const mapping::GridGeometry& grid);
// MAP_LAYER_CLASS_PROBABILITY expands to one layer per class. InvalidArgument names the index.
absl::StatusOr<std::vector<mapping::LayerRequest>> layersOf(
    const google::protobuf::RepeatedField<int>& layers, int classes);
v1::MapLayer protoLayer(mapping::LayerKind kind);
// The API's layers under the names the map gives their bands (mapping::layerKindName), in the
// order the CLI lists them.
const std::vector<std::pair<std::string, v1::MapLayer>>& namedLayers();
void setGeometry(const mapping::GridGeometry& grid, v1::GridGeometry* out);
// The GeoTIFF codec and level of an export; InvalidArgument naming `compression` or
// `compression_level` for a value the enum does not name or the codec does not take.
absl::StatusOr<mapping::GeoTiffOptions> compressionOf(const v1::ExportMapRequest& request);
v1::TiffCompression protoCompression(mapping::TiffCompression compression);
// NotFound for a planner the enum does not name; UNSPECIFIED is the default planner.
absl::StatusOr<planner::PlannerKind> plannerOf(v1::Planner planner);
v1::Planner protoPlanner(planner::PlannerKind kind);
// InvalidArgument naming `unknown_cells` for a value the enum does not name.
absl::StatusOr<planner::UnknownCellPolicy> unknownCellsOf(v1::UnknownCellPolicy policy);
v1::UnknownCellPolicy protoUnknownCells(planner::UnknownCellPolicy policy);
// InvalidArgument naming `novel_cells` for a value the enum does not name.
absl::StatusOr<planner::NovelCellPolicy> novelCellsOf(v1::NovelCellPolicy policy);
v1::NovelCellPolicy protoNovelCells(planner::NovelCellPolicy policy);
// The request's pricing (risk weight, CVaR, unknown and novel cells): one reading for the
// server and offline planning alike. Ranges are checked by CostField::build.
absl::StatusOr<planner::CostOptions> costOptionsOf(const v1::PlanPathRequest& request);
absl::StatusOr<planner::CostOptions> costOptionsOf(const v1::RoutePricing& pricing);

// A rehearsal export's pricing: band "planner_cost_per_m" (CostField::costPerMetre, NaN on
// obstacles) and the cost options as REGOLITH_PLANNER_* metadata.
mapping::ExportExtras pricingExtras(const planner::CostField& field);
// Those options back from an export's metadata; nullopt for an export without them,
// InvalidArgument naming the item for a malformed one.
absl::StatusOr<std::optional<planner::CostOptions>> pricingOfExport(
    const std::map<std::string, std::string>& metadata);

// The cells of tile (row, column) in a tiling of `grid` by tile_size x tile_size cells from its
// south-west corner, clipped at the grid's edge; OutOfRange outside the grid.
absl::StatusOr<mapping::CellRange> tileRange(const mapping::GridGeometry& grid, std::uint32_t row,
                                             std::uint32_t column, int tile_size);
// One layer over `range`, north-up (row 0 the northern-most), named as exports name it.
void layerToProto(const mapping::MapSnapshot& snapshot, const mapping::LayerRequest& request,
                  const mapping::CellRange& range, v1::LayerData* out);

// A model bundle as the API describes it: `name` in the model library, the registry's
// `generation`, the data contract, idle and novelty rules, and the provenance.
void modelToProto(const std::string& name, const classifier::BundleInfo& info,
                  std::uint64_t generation, v1::ModelInfo* out);
// A named snapshot of the library.
void snapshotToProto(const mapping::SnapshotEntry& entry, v1::SnapshotInfo* out);

}  // namespace regolith::api
