// Rehearsal = live: a server with a prior map plans a route; its GeoTIFF export, priced the
// same way, rebuilds the very cost field the server planned on, so the route, the grid optimum
// and an offline `regolith plan --map` all cost what they cost on the server.
#include <gtest/gtest.h>

#include <cmath>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <limits>
#include <nlohmann/json.hpp>

#include "E2eSupport.h"
#include "regolith/api/Conversions.h"
#include "regolith/clients/RegolithClient.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/mapping/Export.h"
#include "regolith/planner/RoutePlanner.h"

namespace regolith {
namespace {
namespace fs = std::filesystem;

double relative(double a, double b) { return std::abs(a - b) / std::max(std::abs(b), 1e-12); }

TEST(Rehearsal, AnExportPlansExactlyAsTheServerDid) {
  const fs::path dir = e2e::freshDir("rehearsal");
  const std::string model = (dir / "model").string();
  ASSERT_TRUE(e2e::trainSmallModel(dir, model, 2, 1).ok());
  const std::vector<std::string> site = {"--model",    model,   "--map-origin", "-30,-30",
                                         "--map-size", "60,60", "--resolution", "0.5"};
  // The map's CRS and grid, for a prior map in it.
  v1::ServerInfo info;
  {
    auto server =
        clients::ServerProcess::start(REGOLITH_SERVER_BINARY, site, (dir / "probe").string());
    ASSERT_TRUE(server.ok()) << server.status();
    clients::RegolithClient c((*server)->address());
    ASSERT_TRUE(c.waitReady(10).ok());
    auto i = c.info();
    ASSERT_TRUE(i.ok()) << i.status();
    info = *i;
    EXPECT_TRUE((*server)->stop().ok());
  }
  // A prior from "orbit": costly ground over the eastern half, cheap in the west.
  mapping::RasterSet prior;
  const auto& pg = info.map().geometry();
  prior.geometry.origin_m = {pg.min_x_m(), pg.min_y_m()};
  prior.geometry.resolution_m = pg.resolution_m();
  prior.geometry.rows = static_cast<int>(pg.rows());
  prior.geometry.columns = static_cast<int>(pg.columns());
  prior.crs_wkt = info.map().crs_wkt();
  mapping::Layer cost = mapping::Layer::Constant(prior.geometry.rows, prior.geometry.columns, 0.3f);
  cost.rightCols(prior.geometry.columns / 2).setConstant(1.8f);
  prior.bands.push_back({"cost", "", cost});
  const std::string prior_path = (dir / "prior.tif").string();
  ASSERT_TRUE(mapping::writeGeoTiff(prior_path, prior).ok());

  auto args = site;
  args.insert(args.end(), {"--prior-map", prior_path, "--prior-weight", "3"});
  auto server =
      clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args, (dir / "server").string());
  ASSERT_TRUE(server.ok()) << server.status();
  clients::RegolithClient c((*server)->address());
  ASSERT_TRUE(c.waitReady(10).ok());
  auto estimates = c.stream(*api::chunksFromRecording(e2e::missionLog(), "rover-r", 4, 50));
  ASSERT_TRUE(estimates.ok()) << estimates.status();

  v1::PlanPathRequest req;
  req.mutable_start()->set_x_m(-25), req.mutable_start()->set_y_m(-25);
  req.mutable_goal()->set_x_m(25), req.mutable_goal()->set_y_m(22);
  req.set_risk_weight(2);
  req.set_cvar_alpha(0.2);
  req.set_time_budget_s(0.5);
  auto live = c.plan(req, 30);
  ASSERT_TRUE(live.ok()) << live.status();

  v1::ExportMapRequest ex;
  ex.set_format(v1::EXPORT_FORMAT_GEOTIFF);
  ex.mutable_pricing()->set_risk_weight(2);
  ex.mutable_pricing()->set_cvar_alpha(0.2);
  const std::string tif = (dir / "rehearsal.tif").string();
  ASSERT_TRUE(c.exportMap(ex, tif).ok());
  // Pricing a PNG export is refused, naming the field.
  ex.set_format(v1::EXPORT_FORMAT_PNG);
  auto png = c.exportMap(ex, (dir / "x.png").string());
  EXPECT_EQ(png.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(png.status().message().find("pricing"), std::string::npos);

  // Offline, from the file alone.
  auto snapshot = mapping::readSnapshotGeoTiff(tif);
  ASSERT_TRUE(snapshot.ok()) << snapshot.status();
  auto metadata = mapping::readGeoTiffMetadata(tif);
  ASSERT_TRUE(metadata.ok());
  auto pricing = api::pricingOfExport(*metadata);
  ASSERT_TRUE(pricing.ok() && pricing->has_value()) << pricing.status();
  EXPECT_EQ((*pricing)->risk_weight, 2);
  EXPECT_EQ((*pricing)->cvar_alpha, 0.2);
  auto field = planner::CostField::build(*snapshot, **pricing);
  ASSERT_TRUE(field.ok()) << field.status();

  std::vector<planner::Position> waypoints;
  for (const auto& w : live->waypoints()) waypoints.emplace_back(w.x_m(), w.y_m());
  EXPECT_LT(relative(field->routeCost(waypoints), live->report().cost()), 1e-6);
  auto grid = planner::gridOptimalRoute(*field, {-25, -25}, {25, 22});
  ASSERT_TRUE(grid.ok()) << grid.status();
  EXPECT_LT(relative(field->routeCost(*grid), live->report().grid_optimal_cost()), 1e-6);

  // The exported band is the planner's own cost per metre, the prior's east-west step in it.
  auto raster = mapping::readGeoTiff(tif);
  ASSERT_TRUE(raster.ok());
  const mapping::Layer* band = nullptr;
  for (const auto& b : raster->bands)
    if (b.name == "planner_cost_per_m") band = &b.values;
  ASSERT_NE(band, nullptr);
  const mapping::Layer want = field->costPerMetre();
  float worst = 0;
  for (Eigen::Index k = 0; k < want.size(); ++k) {
    const float w = want.data()[k], g = band->data()[k];
    if (std::isinf(w)) {
      EXPECT_TRUE(std::isnan(g)) << k;
    } else {
      worst = std::max(worst, std::abs(w - g));
    }
  }
  EXPECT_LT(worst, 1e-6f);
  const int row = prior.geometry.rows - 2;  // far from the mission's track
  EXPECT_GT((*band)(row, prior.geometry.columns - 2), (*band)(row, 1) + 1.0f)
      << "the prior's costly east reaches the planner";

  // The CLI plans on the file with the file's pricing and finds the same grid optimum.
  const std::string out = (dir / "offline.json").string();
  const std::string cmd = std::string(REGOLITH_CLI_BINARY) + " plan --map " + tif +
                          " --from -25,-25 --to 25,22 --time 0.3 --json " + out + " > " +
                          (dir / "cli.log").string() + " 2>&1";
  ASSERT_EQ(std::system(cmd.c_str()), 0);
  const auto offline = nlohmann::json::parse(std::ifstream(out));
  EXPECT_LT(
      relative(offline["grid_optimal_cost"].get<double>(), live->report().grid_optimal_cost()),
      1e-6);
  EXPECT_TRUE((*server)->stop().ok());
  fs::remove_all(dir);
}

}  // namespace
}  // namespace regolith
