#pragma once
// The demo's mission steps against a running server (clients-internal): stream and score the
// mission, score and export the map, choose route ends where caution matters, plan both ways.

#include <Eigen/Core>
#include <cstddef>
#include <filesystem>
#include <nlohmann/json.hpp>
#include <string>
#include <utility>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::clients::demo {

// A cautious planner's risk weight: a fully uncertain cell costs 5 more per metre.
inline constexpr double kCautiousLambda = 5.0;

// The mission streamed, each classified estimate scored against the log's labels.
struct StreamScore {
  std::size_t estimates = 0;
  int scored = 0, idle = 0;
  double window_accuracy = 0, mean_entropy = 0;
};
absl::StatusOr<StreamScore> streamMission(RegolithClient& client,
                                          const telemetry::Recording& mission);

// The map's observed cells against the site's ground truth (GeoTIFF), and their calibration.
struct MapScore {
  int observed = 0;
  double accuracy = 0, ece = 0;
  nlohmann::json reliability = nlohmann::json::array();
};
absl::StatusOr<MapScore> scoreMap(RegolithClient& client, const std::string& ground_truth);

// Every export format into `out`; bytes per file name.
absl::StatusOr<nlohmann::json> exportEverything(RegolithClient& client,
                                                const std::filesystem::path& out);

// The log's x_m, y_m track.
absl::StatusOr<std::vector<Eigen::Vector2d>> trackOf(const telemetry::Recording& log);

// Two points of the driven track where going back along the (known) track is much longer than
// the straight line across never-observed ground (see Demo.cpp).
absl::StatusOr<std::pair<Eigen::Vector2d, Eigen::Vector2d>> routeEnds(
    const std::vector<Eigen::Vector2d>& track, const std::string& exported_map);

// A plain (lambda 0) and a cautious (lambda 5) route between the ends; GeoJSON files in `out`.
absl::StatusOr<nlohmann::json> planBothWays(RegolithClient& client, const Eigen::Vector2d& from,
                                            const Eigen::Vector2d& to, double plan_seconds,
                                            const std::filesystem::path& out);

}  // namespace regolith::clients::demo
