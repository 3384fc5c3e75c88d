// Route quality against time for every OMPL planner on a 1000 x 1000 field with obstacles,
// soft ground and uncertain patches: ratio of each route's cost to the grid optimum, for
// several time budgets and repeated trials (each trial draws fresh random samples); ratios
// over exact routes only, `exact` counts them.
//
// Run: build/bench/bench_planners [--trials N] [--planner NAME] [--size CELLS] [--json FILE]
//      (about 2 minutes at the default 1000 cells per side)
#include <algorithm>
#include <cstdio>
#include <cstring>
#include <fstream>
#include <nlohmann/json.hpp>
#include <string>
#include <vector>

#include "Fields.h"
#include "regolith/planner/RoutePlanner.h"

int main(int argc, char** argv) {
  using namespace regolith;
  int trials = 3;
  int n = 1000;  // cells per side
  std::string json_path, only;
  for (int i = 1; i < argc; ++i) {
    if (!std::strcmp(argv[i], "--trials") && i + 1 < argc) trials = std::atoi(argv[++i]);
    if (!std::strcmp(argv[i], "--json") && i + 1 < argc) json_path = argv[++i];
    if (!std::strcmp(argv[i], "--planner") && i + 1 < argc) only = argv[++i];
    if (!std::strcmp(argv[i], "--size") && i + 1 < argc) n = std::atoi(argv[++i]);
  }
  auto field = planner::CostField::build(bench::obstacleField(n), {1.0});
  if (!field.ok()) return 1;
  const planner::Position start(2, 2), goal(n * 0.5 - 2, n * 0.5 - 2);
  auto grid = planner::gridOptimalRoute(*field, start, goal);
  if (!grid.ok()) {
    std::fprintf(stderr, "%s\n", std::string(grid.status().message()).c_str());
    return 1;
  }
  const double optimum = field->routeCost(*grid);
  std::printf("%d x %d cells of 0.5 m, lambda 1; grid optimum cost %.1f over %.1f m\n", n, n, optimum,
              field->evaluate(*grid).length_m);
  std::printf("%-14s %8s %10s %10s %10s %8s\n", "planner", "budget s", "ratio min", "ratio mean", "ratio max", "exact");
  nlohmann::json out = {{"grid_optimal_cost", optimum}, {"results", nlohmann::json::array()}};
  for (const auto& name : planner::plannerNames()) {
    if (!only.empty() && name != only) continue;
    for (double budget : {0.25, 0.5, 1.0, 2.0}) {
      std::vector<double> ratios;
      int exact = 0;
      for (int t = 0; t < trials; ++t) {
        planner::PlanRequest req;
        req.start = start;
        req.goal = goal;
        req.planner = *planner::plannerFromName(name);
        req.time_budget_s = budget;
        auto route = planner::planRoute(*field, req);
        // Only exact routes are comparable: an approximate one stops short of the goal.
        if (!route.ok() || !route->exact) {
          if (std::getenv("REGOLITH_BENCH_VERBOSE")) {
            std::fprintf(stderr, "  %s: %s\n", name.c_str(),
                         route.ok() ? "approximate route" : std::string(route.status().message()).c_str());
          }
          continue;
        }
        ratios.push_back(route->ratio_to_grid_optimum);
        ++exact;
      }
      if (ratios.empty()) {
        std::printf("%-14s %8.2f %10s\n", name.c_str(), budget, "no exact route");
        out["results"].push_back({{"planner", name}, {"budget_s", budget}, {"routes", 0}});
        continue;
      }
      double mean = 0;
      for (double r : ratios) mean += r;
      mean /= static_cast<double>(ratios.size());
      const auto [lo, hi] = std::minmax_element(ratios.begin(), ratios.end());
      std::printf("%-14s %8.2f %10.3f %10.3f %10.3f %5d/%d\n", name.c_str(), budget, *lo, mean, *hi, exact, trials);
      std::fflush(stdout);
      out["results"].push_back({{"planner", name}, {"budget_s", budget}, {"routes", ratios.size()},
                                {"ratio_min", *lo}, {"ratio_mean", mean}, {"ratio_max", *hi}, {"exact", exact}});
    }
  }
  if (!json_path.empty()) std::ofstream(json_path) << out.dump(2) << "\n";
  return 0;
}
