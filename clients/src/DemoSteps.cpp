#include "DemoSteps.h"

#include <chrono>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <iostream>
#include <map>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/MetricsReport.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/RouteReport.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/mapping/Export.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/telemetry/LabelledCsv.h"

namespace regolith::clients::demo {
namespace fs = std::filesystem;
namespace {

// Majority ground-truth label of the log samples inside [t0, t1].
int labelOver(const telemetry::Recording& log, std::int64_t t0, std::int64_t t1) {
  const auto begin =
      std::lower_bound(log.time_ns.begin(), log.time_ns.end(), t0) - log.time_ns.begin();
  const auto end =
      std::upper_bound(log.time_ns.begin(), log.time_ns.end(), t1) - log.time_ns.begin();
  std::map<int, int> counts;
  for (auto i = begin; i < end; ++i) ++counts[log.labels[i]];
  int best = -1, n = -1;
  for (const auto& [label, c] : counts) {
    if (c > n) best = label, n = c;
  }
  return best;
}

}  // namespace

absl::StatusOr<StreamScore> streamMission(RegolithClient& client,
                                          const telemetry::Recording& mission) {
  auto chunks = api::chunksFromRecording(mission, "demo-rover", 4, 50);
  if (!chunks.ok()) return chunks.status();
  StreamScore score;
  int right = 0;
  auto estimates = client.stream(*chunks, {}, [&](const v1::TerrainEstimate& e) {
    if (e.idle()) {  // standing still: not classified
      ++score.idle;
      return;
    }
    const int truth = labelOver(mission, e.span().start_ns(), e.span().end_ns());
    right += static_cast<int>(e.predicted_class()) == truth;
    score.mean_entropy += e.predictive_entropy_nats();
    ++score.scored;
    if (score.scored % 50 == 0) std::cout << "  " << score.scored << " estimates\n" << std::flush;
  });
  if (!estimates.ok()) return estimates.status();
  score.estimates = estimates->size();
  if (score.scored) {
    score.window_accuracy = static_cast<double>(right) / score.scored;
    score.mean_entropy /= score.scored;
  }
  std::cout << absl::StrFormat(
      "  %d estimates (%d idle, standing still), window accuracy %.3f, mean entropy %.3f nats\n",
      score.estimates, score.idle, score.window_accuracy, score.mean_entropy);
  return score;
}

absl::StatusOr<MapScore> scoreMap(RegolithClient& client, const std::string& ground_truth) {
  v1::GetMapRequest map_request;
  map_request.add_layers(v1::MAP_LAYER_ARGMAX_CLASS);
  map_request.add_layers(v1::MAP_LAYER_OBSERVATION_COUNT);
  map_request.add_layers(v1::MAP_LAYER_CLASS_PROBABILITY);  // one layer per class, from index 2
  auto map = client.getMap(map_request);
  if (!map.ok()) return map.status();
  auto truth = mapping::readGeoTiff(ground_truth);
  if (!truth.ok()) return truth.status();
  const auto& g = map->geometry();
  const auto& argmax = map->layers(0).values();
  const auto& count = map->layers(1).values();
  MapScore score;
  int correct_cells = 0;
  std::vector<float> cell_confidence;  // the map's probability of its most probable class
  std::vector<bool> cell_correct;
  for (std::uint32_t r = 0; r < g.rows(); ++r) {
    for (std::uint32_t c = 0; c < g.columns(); ++c) {
      const int i = static_cast<int>(r * g.columns() + c);
      if (count[i] <= 0) continue;
      ++score.observed;
      // GetMap rows are north-up; the raster is south-first.
      const float true_class =
          truth->bands[0].values(static_cast<int>(g.rows() - 1 - r), static_cast<int>(c));
      const auto k = static_cast<int>(std::lround(argmax[i]));
      const bool right = k == std::lround(true_class);
      correct_cells += right;
      cell_confidence.push_back(map->layers(2 + k).values(i));
      cell_correct.push_back(right);
    }
  }
  score.accuracy = score.observed ? static_cast<double>(correct_cells) / score.observed : 0;
  std::cout << absl::StrFormat("  %d observed cells, map accuracy %.3f\n", score.observed,
                               score.accuracy);
  // Calibration of the map: do cells that say p = 0.8 hold the right class ~80 % of the time?
  score.ece = classifier::topLabelEce(cell_confidence, cell_correct, 10);
  for (int b = 0; b < 10; ++b) {
    double conf = 0;
    int n = 0, hits = 0;
    for (std::size_t i = 0; i < cell_confidence.size(); ++i) {
      if (std::min(9, static_cast<int>(cell_confidence[i] * 10)) != b) continue;
      conf += cell_confidence[i], hits += cell_correct[i], ++n;
    }
    if (n == 0) continue;
    score.reliability.push_back({{"confidence_from", b / 10.0},
                                 {"cells", n},
                                 {"mean_confidence", conf / n},
                                 {"accuracy", static_cast<double>(hits) / n}});
    std::cout << absl::StrFormat("    cells with p in [%.1f, %.1f): %4d, mean p %.2f, right %.2f\n",
                                 b / 10.0, (b + 1) / 10.0, n, conf / n,
                                 static_cast<double>(hits) / n);
  }
  std::cout << absl::StrFormat("  map calibration: top-label ECE %.3f (10 bins)\n", score.ece);
  return score;
}

// Step 5b: every export format into `out`; bytes per file.
absl::StatusOr<nlohmann::json> exportEverything(RegolithClient& client, const fs::path& out) {
  nlohmann::json exports = nlohmann::json::object();
  for (const auto& [format, name] : {std::pair{v1::EXPORT_FORMAT_GEOTIFF, "map.tif"},
                                     std::pair{v1::EXPORT_FORMAT_COG, "map-cog.tif"},
                                     std::pair{v1::EXPORT_FORMAT_PNG, "map.png"},
                                     std::pair{v1::EXPORT_FORMAT_PNG_COST, "map-cost.png"},
                                     std::pair{v1::EXPORT_FORMAT_PNG_ENTROPY, "map-entropy.png"},
                                     std::pair{v1::EXPORT_FORMAT_OCTOMAP, "map.ot"},
                                     std::pair{v1::EXPORT_FORMAT_OCTOMAP_COST, "map-cost.ot"},
                                     std::pair{v1::EXPORT_FORMAT_TERRAIN_OCTREE, "terrain.ot"}}) {
    v1::ExportMapRequest req;
    req.set_format(format);
    req.set_with_sidecars(true);
    auto bytes = client.exportMap(req, (out / name).string());
    if (!bytes.ok()) {
      return absl::Status(bytes.status().code(),
                          absl::StrCat("export ", name, ": ", bytes.status().message()));
    }
    exports[name] = *bytes;
    std::cout << absl::StrFormat("  %s: %d bytes\n", (out / name).string(), *bytes);
  }
  return exports;
}

// Step 6a: two points of the driven track where going back along the (known) track is much
// longer than the straight line across never-observed ground. Of ~30 track points, the pair
// whose grid-optimal routes on the exported map differ most between lambda 0 and lambda 5:
// where the bold route would cost a cautious planner most more than its own.
absl::StatusOr<std::pair<Eigen::Vector2d, Eigen::Vector2d>> routeEnds(
    const std::vector<Eigen::Vector2d>& track, const std::string& exported_map) {
  auto saved = mapping::readSnapshotGeoTiff(exported_map);
  if (!saved.ok()) return saved.status();
  auto bold_field = planner::CostField::build(*saved, {0.0});
  if (!bold_field.ok()) return bold_field.status();
  auto cautious_field = planner::CostField::build(*saved, {kCautiousLambda});
  if (!cautious_field.ok()) return cautious_field.status();
  const auto n = track.size();
  std::size_t a = n / 5, b = n * 4 / 5;
  double best_gap = -1;
  const std::size_t stride = std::max<std::size_t>(100, n / 30);
  for (std::size_t i = 0; i < n; i += stride) {
    for (std::size_t j = i + stride; j < n; j += stride) {
      if ((track[j] - track[i]).norm() < 15) continue;
      auto bold = planner::gridOptimalRoute(*bold_field, track[i], track[j]);
      auto cautious = planner::gridOptimalRoute(*cautious_field, track[i], track[j]);
      if (!bold.ok() || !cautious.ok()) continue;
      // A large saving makes the difference plain to see (and easy for a sampling planner).
      const double cautious_cost = cautious_field->routeCost(*cautious);
      const double gap = (cautious_field->routeCost(*bold) - cautious_cost) / cautious_cost;
      if (gap > best_gap) best_gap = gap, a = i, b = j;
    }
  }
  return std::pair{track[a], track[b]};
}

// Step 6b: a plain (lambda 0) and a cautious (lambda 5) route between the ends, as GeoJSON.
absl::StatusOr<nlohmann::json> planBothWays(RegolithClient& client, const Eigen::Vector2d& from,
                                            const Eigen::Vector2d& to, double plan_seconds,
                                            const fs::path& out) {
  nlohmann::json routes = nlohmann::json::array();
  for (double lambda : {0.0, kCautiousLambda}) {
    v1::PlanPathRequest req;
    req.mutable_start()->set_x_m(from.x());
    req.mutable_start()->set_y_m(from.y());
    req.mutable_goal()->set_x_m(to.x());
    req.mutable_goal()->set_y_m(to.y());
    req.set_risk_weight(lambda);
    req.set_planner(v1::PLANNER_BIT_STAR);  // the most reliable near-optimum in bench_planners
    req.set_time_budget_s(plan_seconds);
    auto route = client.plan(req, plan_seconds + 30);
    if (!route.ok()) return route.status();
    const auto& rep = route->report();
    std::cout << absl::StrFormat(
        "  lambda %.1f: %s, length %.1f m, cost %.1f (grid optimum %.1f, ratio %.3f), max U %.2f, "
        "unknown %.0f%%\n",
        lambda, route->planner(), rep.length_m(), rep.cost(), rep.grid_optimal_cost(),
        rep.ratio_to_grid_optimum(), rep.max_uncertainty(), 100 * rep.unknown_fraction());
    auto j = routeJson(*route);
    j["risk_weight"] = lambda;
    routes.push_back(std::move(j));
    std::ofstream(out / absl::StrCat("route_lambda_", lambda, ".geojson"))
        << routeGeoJson(*route).dump() << "\n";
  }
  return routes;
}

absl::StatusOr<std::vector<Eigen::Vector2d>> trackOf(const telemetry::Recording& log) {
  auto xi = log.columnIndex("x_m"), yi = log.columnIndex("y_m");
  if (!xi.ok()) return xi.status();
  if (!yi.ok()) return yi.status();
  std::vector<Eigen::Vector2d> track;
  for (Eigen::Index i = 0; i < log.sampleCount(); ++i)
    track.emplace_back(log.values(*xi, i), log.values(*yi, i));
  return track;
}

}  // namespace regolith::clients::demo
