#include "regolith/api/Conversions.h"

#include <cmath>
#include <limits>
#include <optional>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/telemetry/ChannelLayout.h"

namespace regolith::api {

namespace {

// One row per value: the core enum and its API counterpart.
template <typename Core, typename Proto>
struct Row {
  Core core;
  Proto proto;
};

constexpr Row<mapping::LayerKind, v1::MapLayer> kLayers[] = {
    {mapping::LayerKind::kCost, v1::MAP_LAYER_COST},
    {mapping::LayerKind::kRiskCost, v1::MAP_LAYER_RISK_COST},
    {mapping::LayerKind::kEntropy, v1::MAP_LAYER_ENTROPY},
    {mapping::LayerKind::kEpistemic, v1::MAP_LAYER_EPISTEMIC},
    {mapping::LayerKind::kObservationCount, v1::MAP_LAYER_OBSERVATION_COUNT},
    {mapping::LayerKind::kArgmaxClass, v1::MAP_LAYER_ARGMAX_CLASS},
    {mapping::LayerKind::kElevation, v1::MAP_LAYER_ELEVATION},
    {mapping::LayerKind::kClassifierEntropy, v1::MAP_LAYER_CLASSIFIER_ENTROPY},
    {mapping::LayerKind::kMutualInformation, v1::MAP_LAYER_MUTUAL_INFORMATION},
    {mapping::LayerKind::kLastUpdate, v1::MAP_LAYER_LAST_UPDATE},
    {mapping::LayerKind::kNovelty, v1::MAP_LAYER_NOVELTY},
    {mapping::LayerKind::kClassProbability, v1::MAP_LAYER_CLASS_PROBABILITY},
};
constexpr Row<mapping::TiffCompression, v1::TiffCompression> kCompressions[] = {
    {mapping::TiffCompression::kDeflate, v1::TIFF_COMPRESSION_DEFLATE},
    {mapping::TiffCompression::kZstd, v1::TIFF_COMPRESSION_ZSTD},
    {mapping::TiffCompression::kLzw, v1::TIFF_COMPRESSION_LZW},
    {mapping::TiffCompression::kNone, v1::TIFF_COMPRESSION_NONE},
};
constexpr Row<planner::PlannerKind, v1::Planner> kPlanners[] = {
    {planner::PlannerKind::kInformedRrtStar, v1::PLANNER_INFORMED_RRT_STAR},
    {planner::PlannerKind::kRrtStar, v1::PLANNER_RRT_STAR},
    {planner::PlannerKind::kBitStar, v1::PLANNER_BIT_STAR},
    {planner::PlannerKind::kPrmStar, v1::PLANNER_PRM_STAR},
    {planner::PlannerKind::kRrtConnect, v1::PLANNER_RRT_CONNECT},
    {planner::PlannerKind::kAbitStar, v1::PLANNER_ABIT_STAR},
    {planner::PlannerKind::kAitStar, v1::PLANNER_AIT_STAR},
    {planner::PlannerKind::kLazyPrmStar, v1::PLANNER_LAZY_PRM_STAR},
    {planner::PlannerKind::kFmtStar, v1::PLANNER_FMT_STAR},
};
constexpr Row<planner::UnknownCellPolicy, v1::UnknownCellPolicy> kUnknownCells[] = {
    {planner::UnknownCellPolicy::kPrior, v1::UNKNOWN_CELL_POLICY_PRIOR},
    {planner::UnknownCellPolicy::kForbidden, v1::UNKNOWN_CELL_POLICY_FORBIDDEN},
};
constexpr Row<planner::NovelCellPolicy, v1::NovelCellPolicy> kNovelCells[] = {
    {planner::NovelCellPolicy::kAsUnknown, v1::NOVEL_CELL_POLICY_AS_UNKNOWN},
    {planner::NovelCellPolicy::kTrust, v1::NOVEL_CELL_POLICY_TRUST},
};

// Whether an UNSPECIFIED (0) API value means the default, the table's first row.
enum class Unspecified { kDefault, kInvalid };

// The core value of an API value; nullopt for a value the table does not hold.
template <typename Core, typename Proto, std::size_t N>
std::optional<Core> coreOf(const Row<Core, Proto> (&table)[N], Proto value,
                           Unspecified unspecified = Unspecified::kDefault) {
  if (static_cast<int>(value) == 0 && unspecified == Unspecified::kDefault) return table[0].core;
  for (const auto& row : table) {
    if (row.proto == value) return row.core;
  }
  return std::nullopt;
}

template <typename Core, typename Proto, std::size_t N>
Proto protoOf(const Row<Core, Proto> (&table)[N], Core value) {
  for (const auto& row : table) {
    if (row.core == value) return row.proto;
  }
  return static_cast<Proto>(0);
}

}  // namespace

absl::StatusOr<mapping::Region> regionOf(const v1::Region& r, const mapping::GridGeometry& g) {
  if (r.min_x_m() == 0 && r.min_y_m() == 0 && r.max_x_m() == 0 && r.max_y_m() == 0)
    return g.extent();
  return mapping::Region{{r.min_x_m(), r.min_y_m()}, {r.max_x_m(), r.max_y_m()}};
}

absl::StatusOr<mapping::GeoTiffOptions> compressionOf(const v1::ExportMapRequest& request) {
  mapping::GeoTiffOptions options;
  const auto codec = coreOf(kCompressions, request.compression());
  if (!codec) {
    return absl::InvalidArgumentError(
        absl::StrCat("compression: unknown value ", static_cast<int>(request.compression())));
  }
  options.compression = *codec;
  options.level = static_cast<int>(std::min<std::uint32_t>(request.compression_level(), 1000));
  if (auto s = mapping::checkGeoTiffOptions(options); !s.ok()) {
    return absl::InvalidArgumentError(absl::StrCat("compression_level: ", s.message()));
  }
  return options;
}

v1::TiffCompression protoCompression(mapping::TiffCompression compression) {
  return protoOf(kCompressions, compression);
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
    const auto kind = coreOf(kLayers, static_cast<v1::MapLayer>(layers[i]), Unspecified::kInvalid);
    if (!kind) {
      return absl::InvalidArgumentError(
          absl::StrCat("layers[", i, "]: ", layers[i], " is not a map layer"));
    }
    if (*kind == mapping::LayerKind::kClassProbability) {
      for (int k = 0; k < classes; ++k) out.push_back({*kind, k});
    } else {
      out.push_back({*kind});
    }
  }
  return out;
}

v1::MapLayer protoLayer(mapping::LayerKind kind) { return protoOf(kLayers, kind); }

const std::vector<std::pair<std::string, v1::MapLayer>>& namedLayers() {
  static const auto* table = [] {
    auto* t = new std::vector<std::pair<std::string, v1::MapLayer>>;
    for (const auto& row : kLayers) t->emplace_back(mapping::layerKindName(row.core), row.proto);
    return t;
  }();
  return *table;
}

void setGeometry(const mapping::GridGeometry& g, v1::GridGeometry* out) {
  out->set_min_x_m(g.origin_m.x());
  out->set_min_y_m(g.origin_m.y());
  out->set_resolution_m(g.resolution_m);
  out->set_columns(static_cast<std::uint32_t>(g.columns));
  out->set_rows(static_cast<std::uint32_t>(g.rows));
}

absl::StatusOr<planner::PlannerKind> plannerOf(v1::Planner p) {
  if (const auto kind = coreOf(kPlanners, p)) return *kind;
  return absl::NotFoundError(
      absl::StrCat("planner: ", static_cast<int>(p), " is not a known planner"));
}

v1::Planner protoPlanner(planner::PlannerKind kind) { return protoOf(kPlanners, kind); }

absl::StatusOr<planner::UnknownCellPolicy> unknownCellsOf(v1::UnknownCellPolicy policy) {
  if (const auto p = coreOf(kUnknownCells, policy)) return *p;
  return absl::InvalidArgumentError(
      absl::StrCat("unknown_cells: ", static_cast<int>(policy), " is not an unknown-cell policy"));
}

v1::UnknownCellPolicy protoUnknownCells(planner::UnknownCellPolicy policy) {
  return protoOf(kUnknownCells, policy);
}

absl::StatusOr<planner::NovelCellPolicy> novelCellsOf(v1::NovelCellPolicy policy) {
  if (const auto p = coreOf(kNovelCells, policy)) return *p;
  return absl::InvalidArgumentError(
      absl::StrCat("novel_cells: ", static_cast<int>(policy), " is not a novel-cell policy"));
}

v1::NovelCellPolicy protoNovelCells(planner::NovelCellPolicy policy) {
  return protoOf(kNovelCells, policy);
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
  extras.metadata = {{"REGOLITH_PLANNER_RISK_WEIGHT", absl::StrFormat("%.17g", o.risk_weight)},
                     {"REGOLITH_PLANNER_CVAR_ALPHA", absl::StrFormat("%.17g", o.cvar_alpha)},
                     {"REGOLITH_PLANNER_UNKNOWN_CELLS", planner::policyName(o.unknown_cells)},
                     {"REGOLITH_PLANNER_NOVEL_CELLS", planner::policyName(o.novel_cells)},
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
      return absl::InvalidArgumentError(
          absl::StrCat(key, ": '", text ? *text : "", "' is not a number"));
    }
  }
  const std::string* unknown_name = item("REGOLITH_PLANNER_UNKNOWN_CELLS");
  const std::string* novel_name = item("REGOLITH_PLANNER_NOVEL_CELLS");
  const auto unknown = planner::unknownCellPolicyFromName(unknown_name ? *unknown_name : "");
  const auto novel = planner::novelCellPolicyFromName(novel_name ? *novel_name : "");
  if (!unknown)
    return absl::InvalidArgumentError("REGOLITH_PLANNER_UNKNOWN_CELLS: prior or forbidden");
  if (!novel) return absl::InvalidArgumentError("REGOLITH_PLANNER_NOVEL_CELLS: unknown or trust");
  o.unknown_cells = *unknown;
  o.novel_cells = *novel;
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
  response->set_geographic_crs(frame.geographicCrs());
}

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

void modelToProto(const std::string& name, const classifier::BundleInfo& info,
                  std::uint64_t generation, v1::ModelInfo* m) {
  m->set_name(name);
  m->set_generation(generation);
  m->set_model_id(info.model_id);
  m->set_architecture(info.spec.architecture);
  m->set_uq_method(info.spec.uq_method);
  for (const auto& c : info.class_names) m->add_class_names(c);
  for (const auto& c : info.input_channels) m->add_input_channels(c);
  m->set_sample_rate_hz(info.sample_rate_hz);
  m->set_window_samples(static_cast<std::uint32_t>(info.windows.window_samples));
  m->set_step_samples(static_cast<std::uint32_t>(info.windows.step_samples));
  m->set_subsample_stride(static_cast<std::uint32_t>(info.windows.stride));
  m->set_mc_samples(static_cast<std::uint32_t>(info.spec.mc_samples));
  m->set_inference_precision(info.spec.inference_precision);
  m->set_front_end(info.spec.front_end);
  for (const auto& f : info.spec.member_front_ends) m->add_member_front_ends(f);
  if (auto layout = telemetry::ChannelLayout::providing(info.input_channels); layout.ok())
    m->set_wheel_count(static_cast<std::uint32_t>(layout->wheels()));
  for (const auto& c : info.idle.speed_channels) m->add_idle_speed_channels(c);
  if (!info.idle.speed_channels.empty()) {
    m->set_idle_threshold(info.idle.threshold);
    m->set_idle_min_seconds(info.idle.min_seconds);
  }
  // A figure that was not measured (NaN: a test part with no error to rank) is left out.
  for (const auto& [k, v] : info.provenance.figures()) {
    if (!std::isnan(v)) (*m->mutable_metrics())[k] = v;
  }
  m->set_created_by(info.provenance.created_by);
  m->set_created_utc(info.provenance.created_utc);
  m->set_dataset(info.provenance.dataset);
  if (info.novelty) {
    m->set_has_novelty_threshold(true);
    m->set_novelty_uses_density(info.novelty->density.has_value());
    m->set_novelty_threshold_nats(info.novelty->entropyThresholdNats().value_or(0));
    m->set_novelty_false_alarm(info.novelty->false_alarm);
  }
}

void snapshotToProto(const mapping::SnapshotEntry& e, v1::SnapshotInfo* out) {
  out->set_name(e.name);
  out->set_map_version(e.map_version);
  out->set_observed_cells(e.observed_cells);
  out->set_size_bytes(e.bytes);
  out->set_saved_unix_ms(e.saved_unix_ms);
}

}  // namespace regolith::api
