#include "regolith/server/Conversions.h"

#include <limits>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace regolith::server {

absl::StatusOr<mapping::Region> regionOf(const v1::Region& r, const mapping::GridGeometry& g) {
  if (r.min_x_m() == 0 && r.min_y_m() == 0 && r.max_x_m() == 0 && r.max_y_m() == 0)
    return g.extent();
  return mapping::Region{{r.min_x_m(), r.min_y_m()}, {r.max_x_m(), r.max_y_m()}};
}

absl::StatusOr<mapping::GeoTiffOptions> compressionOf(const v1::ExportMapRequest& request) {
  mapping::GeoTiffOptions options;
  switch (request.compression()) {
    case v1::TIFF_COMPRESSION_UNSPECIFIED:
    case v1::TIFF_COMPRESSION_DEFLATE:
      options.compression = mapping::TiffCompression::kDeflate;
      break;
    case v1::TIFF_COMPRESSION_ZSTD:
      options.compression = mapping::TiffCompression::kZstd;
      break;
    case v1::TIFF_COMPRESSION_LZW:
      options.compression = mapping::TiffCompression::kLzw;
      break;
    case v1::TIFF_COMPRESSION_NONE:
      options.compression = mapping::TiffCompression::kNone;
      break;
    default:
      return absl::InvalidArgumentError(
          absl::StrCat("compression: unknown value ", static_cast<int>(request.compression())));
  }
  options.level = static_cast<int>(std::min<std::uint32_t>(request.compression_level(), 1000));
  if (auto s = mapping::checkGeoTiffOptions(options); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("compression_level: ", s.message()));
  }
  return options;
}

v1::TiffCompression protoCompression(mapping::TiffCompression compression) {
  switch (compression) {
    case mapping::TiffCompression::kDeflate:
      return v1::TIFF_COMPRESSION_DEFLATE;
    case mapping::TiffCompression::kZstd:
      return v1::TIFF_COMPRESSION_ZSTD;
    case mapping::TiffCompression::kLzw:
      return v1::TIFF_COMPRESSION_LZW;
    case mapping::TiffCompression::kNone:
      return v1::TIFF_COMPRESSION_NONE;
  }
  return v1::TIFF_COMPRESSION_UNSPECIFIED;
}

absl::StatusOr<std::vector<mapping::LayerRequest>> layersOf(
    const google::protobuf::RepeatedField<int>& layers, int classes) {
  std::vector<mapping::LayerRequest> out;
  for (int i = 0; i < layers.size(); ++i) {
    // Each layer once: the response's size then follows from the region alone.
    for (int j = 0; j < i; ++j) {
      if (layers[j] == layers[i]) {
        return absl::InvalidArgumentError(
            absl::StrCat("layers[", i, "]: repeats layers[", j, "] (", layers[i], ")"));
      }
    }
    switch (static_cast<v1::MapLayer>(layers[i])) {
      case v1::MAP_LAYER_COST:
        out.push_back({mapping::LayerKind::kCost});
        break;
      case v1::MAP_LAYER_ENTROPY:
        out.push_back({mapping::LayerKind::kEntropy});
        break;
      case v1::MAP_LAYER_OBSERVATION_COUNT:
        out.push_back({mapping::LayerKind::kObservationCount});
        break;
      case v1::MAP_LAYER_ARGMAX_CLASS:
        out.push_back({mapping::LayerKind::kArgmaxClass});
        break;
      case v1::MAP_LAYER_EPISTEMIC:
        out.push_back({mapping::LayerKind::kEpistemic});
        break;
      case v1::MAP_LAYER_ELEVATION:
        out.push_back({mapping::LayerKind::kElevation});
        break;
      case v1::MAP_LAYER_CLASSIFIER_ENTROPY:
        out.push_back({mapping::LayerKind::kClassifierEntropy});
        break;
      case v1::MAP_LAYER_MUTUAL_INFORMATION:
        out.push_back({mapping::LayerKind::kMutualInformation});
        break;
      case v1::MAP_LAYER_LAST_UPDATE:
        out.push_back({mapping::LayerKind::kLastUpdate});
        break;
      case v1::MAP_LAYER_RISK_COST:
        out.push_back({mapping::LayerKind::kRiskCost});
        break;
      case v1::MAP_LAYER_NOVELTY:
        out.push_back({mapping::LayerKind::kNovelty});
        break;
      case v1::MAP_LAYER_CLASS_PROBABILITY:
        for (int k = 0; k < classes; ++k) out.push_back({mapping::LayerKind::kClassProbability, k});
        break;
      default:
        return absl::InvalidArgumentError(
            absl::StrCat("layers[", i, "]: ", layers[i], " is not a map layer"));
    }
  }
  return out;
}

v1::MapLayer protoLayer(mapping::LayerKind kind) {
  switch (kind) {
    case mapping::LayerKind::kCost:
      return v1::MAP_LAYER_COST;
    case mapping::LayerKind::kEntropy:
      return v1::MAP_LAYER_ENTROPY;
    case mapping::LayerKind::kObservationCount:
      return v1::MAP_LAYER_OBSERVATION_COUNT;
    case mapping::LayerKind::kClassProbability:
      return v1::MAP_LAYER_CLASS_PROBABILITY;
    case mapping::LayerKind::kArgmaxClass:
      return v1::MAP_LAYER_ARGMAX_CLASS;
    case mapping::LayerKind::kEpistemic:
      return v1::MAP_LAYER_EPISTEMIC;
    case mapping::LayerKind::kElevation:
      return v1::MAP_LAYER_ELEVATION;
    case mapping::LayerKind::kClassifierEntropy:
      return v1::MAP_LAYER_CLASSIFIER_ENTROPY;
    case mapping::LayerKind::kMutualInformation:
      return v1::MAP_LAYER_MUTUAL_INFORMATION;
    case mapping::LayerKind::kLastUpdate:
      return v1::MAP_LAYER_LAST_UPDATE;
    case mapping::LayerKind::kRiskCost:
      return v1::MAP_LAYER_RISK_COST;
    case mapping::LayerKind::kNovelty:
      return v1::MAP_LAYER_NOVELTY;
  }
  return v1::MAP_LAYER_UNSPECIFIED;
}

void setGeometry(const mapping::GridGeometry& g, v1::GridGeometry* out) {
  out->set_min_x_m(g.origin_m.x());
  out->set_min_y_m(g.origin_m.y());
  out->set_resolution_m(g.resolution_m);
  out->set_columns(static_cast<std::uint32_t>(g.columns));
  out->set_rows(static_cast<std::uint32_t>(g.rows));
}

absl::StatusOr<planner::PlannerKind> plannerOf(v1::Planner p) {
  using planner::PlannerKind;
  switch (p) {
    case v1::PLANNER_UNSPECIFIED:
    case v1::PLANNER_INFORMED_RRT_STAR:
      return PlannerKind::kInformedRrtStar;
    case v1::PLANNER_RRT_STAR:
      return PlannerKind::kRrtStar;
    case v1::PLANNER_BIT_STAR:
      return PlannerKind::kBitStar;
    case v1::PLANNER_PRM_STAR:
      return PlannerKind::kPrmStar;
    case v1::PLANNER_RRT_CONNECT:
      return PlannerKind::kRrtConnect;
    case v1::PLANNER_ABIT_STAR:
      return PlannerKind::kAbitStar;
    case v1::PLANNER_AIT_STAR:
      return PlannerKind::kAitStar;
    case v1::PLANNER_LAZY_PRM_STAR:
      return PlannerKind::kLazyPrmStar;
    case v1::PLANNER_FMT_STAR:
      return PlannerKind::kFmtStar;
    default:
      return absl::NotFoundError(
          absl::StrCat("planner: ", static_cast<int>(p), " is not a known planner"));
  }
}

absl::StatusOr<planner::UnknownCellPolicy> unknownCellsOf(v1::UnknownCellPolicy policy) {
  switch (policy) {
    case v1::UNKNOWN_CELL_POLICY_UNSPECIFIED:
    case v1::UNKNOWN_CELL_POLICY_PRIOR:
      return planner::UnknownCellPolicy::kPrior;
    case v1::UNKNOWN_CELL_POLICY_FORBIDDEN:
      return planner::UnknownCellPolicy::kForbidden;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "unknown_cells: ", static_cast<int>(policy), " is not an unknown-cell policy"));
  }
}

absl::StatusOr<planner::NovelCellPolicy> novelCellsOf(v1::NovelCellPolicy policy) {
  switch (policy) {
    case v1::NOVEL_CELL_POLICY_UNSPECIFIED:
    case v1::NOVEL_CELL_POLICY_AS_UNKNOWN:
      return planner::NovelCellPolicy::kAsUnknown;
    case v1::NOVEL_CELL_POLICY_TRUST:
      return planner::NovelCellPolicy::kTrust;
    default:
      return absl::InvalidArgumentError(absl::StrCat(
          "novel_cells: ", static_cast<int>(policy), " is not a novel-cell policy"));
  }
}

absl::StatusOr<planner::CostOptions> costOptionsOf(const v1::PlanPathRequest& request) {
  v1::RoutePricing pricing;
  pricing.set_risk_weight(request.risk_weight());
  pricing.set_cvar_alpha(request.cvar_alpha());
  pricing.set_unknown_cells(request.unknown_cells());
  pricing.set_novel_cells(request.novel_cells());
  return costOptionsOf(pricing);
}

mapping::ExportExtras pricingExtras(const planner::CostField& field) {
  mapping::ExportExtras extras;
  mapping::Layer band = field.costPerMetre();
  band = band.array().isFinite().select(band, std::numeric_limits<float>::quiet_NaN());
  extras.bands.push_back({"planner_cost_per_m", "1/m", std::move(band)});
  const auto& o = field.options();
  extras.metadata = {
      {"REGOLITH_PLANNER_RISK_WEIGHT", absl::StrFormat("%.17g", o.risk_weight)},
      {"REGOLITH_PLANNER_CVAR_ALPHA", absl::StrFormat("%.17g", o.cvar_alpha)},
      {"REGOLITH_PLANNER_UNKNOWN_CELLS",
       o.unknown_cells == planner::UnknownCellPolicy::kForbidden ? "forbidden" : "prior"},
      {"REGOLITH_PLANNER_NOVEL_CELLS",
       o.novel_cells == planner::NovelCellPolicy::kTrust ? "trust" : "unknown"},
      {"REGOLITH_PLANNER_NOVELTY_SHARE", absl::StrFormat("%.17g", o.novelty_share)}};
  return extras;
}

absl::StatusOr<std::optional<planner::CostOptions>> pricingOfExport(
    const std::map<std::string, std::string>& metadata) {
  const auto item = [&](const char* key) -> const std::string* {
    const auto it = metadata.find(key);
    return it == metadata.end() ? nullptr : &it->second;
  };
  if (!item("REGOLITH_PLANNER_RISK_WEIGHT")) return std::nullopt;
  planner::CostOptions o;
  for (const auto& [key, target] :
       {std::pair<const char*, double*>{"REGOLITH_PLANNER_RISK_WEIGHT", &o.risk_weight},
        {"REGOLITH_PLANNER_CVAR_ALPHA", &o.cvar_alpha},
        {"REGOLITH_PLANNER_NOVELTY_SHARE", &o.novelty_share}}) {
    const std::string* text = item(key);
    if (!text || !absl::SimpleAtod(*text, target)) {
      return absl::InvalidArgumentError(absl::StrCat(key, ": '", text ? *text : "", "' is not a number"));
    }
  }
  const std::string* unknown = item("REGOLITH_PLANNER_UNKNOWN_CELLS");
  const std::string* novel = item("REGOLITH_PLANNER_NOVEL_CELLS");
  if (!unknown || (*unknown != "prior" && *unknown != "forbidden"))
    return absl::InvalidArgumentError("REGOLITH_PLANNER_UNKNOWN_CELLS: prior or forbidden");
  if (!novel || (*novel != "unknown" && *novel != "trust"))
    return absl::InvalidArgumentError("REGOLITH_PLANNER_NOVEL_CELLS: unknown or trust");
  o.unknown_cells = *unknown == "forbidden" ? planner::UnknownCellPolicy::kForbidden
                                            : planner::UnknownCellPolicy::kPrior;
  o.novel_cells = *novel == "trust" ? planner::NovelCellPolicy::kTrust
                                    : planner::NovelCellPolicy::kAsUnknown;
  return o;
}

absl::StatusOr<planner::CostOptions> costOptionsOf(const v1::RoutePricing& request) {
  planner::CostOptions cost;
  cost.risk_weight = request.risk_weight();
  cost.cvar_alpha = request.cvar_alpha();
  auto unknown = unknownCellsOf(request.unknown_cells());
  if (!unknown.ok()) return unknown.status();
  cost.unknown_cells = *unknown;
  auto novel = novelCellsOf(request.novel_cells());
  if (!novel.ok()) return novel.status();
  cost.novel_cells = *novel;
  return cost;
}

void routeToProto(const planner::Route& route, const mapping::GeoFrame& frame,
                  std::uint64_t map_version, v1::PlanPathResponse* response) {
  for (const auto& w : route.waypoints) {
    auto* p = response->add_waypoints();
    p->set_x_m(w.x());
    p->set_y_m(w.y());
    if (auto geo = frame.toGeographic(w); geo.ok()) {
      auto* g = response->add_waypoints_geographic();
      g->set_latitude_deg(geo->latitude_deg);
      g->set_longitude_deg(geo->longitude_deg);
    }
  }
  auto* r = response->mutable_report();
  r->set_length_m(route.stats.length_m);
  r->set_cost(route.stats.cost);
  r->set_grid_optimal_cost(route.grid_optimal_cost);
  r->set_ratio_to_grid_optimum(route.ratio_to_grid_optimum);
  r->set_expected_traversal_cost(route.stats.expected_traversal_cost);
  r->set_max_uncertainty(route.stats.max_uncertainty);
  r->set_mean_uncertainty(route.stats.mean_uncertainty);
  r->set_unknown_fraction(route.stats.unknown_fraction);
  for (double m : route.stats.class_mass) r->add_class_mass(m);
  r->set_exact(route.exact);
  r->set_planning_time_s(route.planning_time_s);
  response->set_planner(route.planner);
  response->set_map_version(map_version);
}

}  // namespace regolith::server

namespace regolith::server {

absl::StatusOr<mapping::CellRange> tileRange(const mapping::GridGeometry& grid, std::uint32_t row,
                                             std::uint32_t column, int tile_size) {
  const std::int64_t r0 = static_cast<std::int64_t>(row) * tile_size;
  const std::int64_t c0 = static_cast<std::int64_t>(column) * tile_size;
  if (r0 >= grid.rows || c0 >= grid.columns) {
    return absl::OutOfRangeError(absl::StrCat("tile (", row, ", ", column, ") of ", tile_size,
                                              " cells lies outside the ", grid.rows, " x ",
                                              grid.columns, " grid"));
  }
  mapping::CellRange range;
  range.row0 = static_cast<int>(r0);
  range.column0 = static_cast<int>(c0);
  range.rows = std::min<int>(tile_size, grid.rows - range.row0);
  range.columns = std::min<int>(tile_size, grid.columns - range.column0);
  range.geometry = grid;
  range.geometry.origin_m =
      grid.origin_m + mapping::Position(range.column0, range.row0) * grid.resolution_m;
  range.geometry.rows = range.rows;
  range.geometry.columns = range.columns;
  return range;
}

void layerToProto(const mapping::MapSnapshot& snapshot, const mapping::LayerRequest& request,
                  const mapping::CellRange& range, v1::LayerData* out) {
  const mapping::Layer values = snapshot.layer(request, range);
  out->set_layer(protoLayer(request.kind));
  out->set_name(snapshot.layerName(request));
  out->set_class_index(static_cast<std::uint32_t>(request.class_index));
  out->mutable_values()->Reserve(static_cast<int>(values.size()));
  for (Eigen::Index r = values.rows() - 1; r >= 0; --r) {  // north-up
    for (Eigen::Index c = 0; c < values.cols(); ++c) out->add_values(values(r, c));
  }
}

}  // namespace regolith::server
