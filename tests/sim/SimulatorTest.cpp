#include <gtest/gtest.h>

#include <filesystem>

#include "regolith/mapping/Export.h"
#include "regolith/sim/Rover.h"
#include "regolith/telemetry/ChannelLayout.h"

namespace regolith::sim {
namespace {

TEST(Site, HasTheRequestedSandFractionAndWritesGroundTruth) {
  SiteOptions o;
  o.width_m = o.height_m = 60;
  auto site = Site::generate(o);
  ASSERT_TRUE(site.ok()) << site.status();
  const double sand = site->classes().cast<double>().mean();
  EXPECT_NEAR(sand, o.sand_fraction, 0.02);
  const auto path = (std::filesystem::temp_directory_path() / "regolith_site_test.tif").string();
  ASSERT_TRUE(site->writeGroundTruth(path).ok());
  auto back = mapping::readGeoTiff(path);
  ASSERT_TRUE(back.ok());
  ASSERT_EQ(back->bands.size(), 2u);
  EXPECT_EQ(back->bands[0].name, "class");
  EXPECT_TRUE(back->bands[0].values.isApprox(site->classes().cast<float>()));
  std::filesystem::remove(path);
}

TEST(Rover, WritesEighteenChannelsAtTheRateWithLabelsFromTheSite) {
  SiteOptions so;
  so.width_m = so.height_m = 60;
  auto site = Site::generate(so);
  ASSERT_TRUE(site.ok());
  RoverOptions ro;
  const auto rec = simulateTraverse(*site, {{-20, -20}, {20, -20}, {20, 20}}, ro);
  ASSERT_GT(rec.sampleCount(), 100 * 60);  // 80 m at <= 0.5 m/s takes well over a minute
  EXPECT_EQ(rec.columns.size(), 6u + 12u + 4u);
  EXPECT_TRUE(rec.columnIndices(telemetry::ChannelLayout::wheelNames(4)).ok());
  EXPECT_EQ(rec.time_ns[1] - rec.time_ns[0], 10'000'000);
  EXPECT_TRUE(rec.values.allFinite());
  const auto x = *rec.columnIndex("x_m"), y = *rec.columnIndex("y_m");
  int both = 0;
  for (Eigen::Index i = 0; i < rec.sampleCount(); i += 97) {
    EXPECT_EQ(rec.labels[i], site->classAt({rec.values(x, i), rec.values(y, i)}));
    both |= 1 << rec.labels[i];
  }
  EXPECT_EQ(both, 3) << "the traverse should cross both rock and sand";
  // Gravity (Mars) is in the accelerometer: az averages near 3.71 m/s^2.
  const auto az = *rec.columnIndex("az");
  EXPECT_NEAR(rec.values.row(az).mean(), 3.71, 0.3);
}

TEST(Rover, ASlowerWheelClockHoldsEachReadingUntilItsNextTick) {
  SiteOptions so;
  so.width_m = so.height_m = 60;
  auto site = Site::generate(so);
  ASSERT_TRUE(site.ok());
  const std::vector<Position> route = {{-20, -20}, {20, -20}};
  RoverOptions every_sample;
  RoverOptions slow_wheels = every_sample;
  slow_wheels.wheel_rate_hz = 6.5;
  const auto a = simulateTraverse(*site, route, every_sample);
  const auto b = simulateTraverse(*site, route, slow_wheels);
  ASSERT_EQ(a.sampleCount(), b.sampleCount());
  ASSERT_GT(a.sampleCount(), 100 * 60);
  const auto wheel_columns = *b.columnIndices(telemetry::ChannelLayout::wheelNames(4));
  const auto gyro_z = *b.columnIndex("wz");
  // The IMU and every other column are the same draws: only the wheels' clock differs.
  EXPECT_EQ(a.values.row(gyro_z), b.values.row(gyro_z));
  const auto speed = wheel_columns.front();
  int ticks = 0;
  for (Eigen::Index i = 0; i < b.sampleCount(); ++i) {
    const bool tick = i == 0 || b.values(speed, i) != b.values(speed, i - 1);
    if (!tick) continue;
    ++ticks;
    // A tick reads what the wheel measured at that sample.
    for (auto c : wheel_columns) ASSERT_EQ(b.values(c, i), a.values(c, i)) << "sample " << i;
  }
  const double seconds = static_cast<double>(b.sampleCount()) / every_sample.rate_hz;
  EXPECT_LE(ticks, std::ceil(seconds * 6.5) + 1);
  EXPECT_GE(ticks, std::floor(seconds * 6.5) - 1) << "a reading that did not change is rare";
}

TEST(Rover, SandNeedsMoreWheelEffortThanRock) {
  SiteOptions so;
  so.width_m = so.height_m = 80;
  auto site = Site::generate(so);
  ASSERT_TRUE(site.ok());
  const auto rec = simulateTraverse(*site, randomWaypoints(*site, 6, 5, 3), RoverOptions{});
  {
    const auto& g = site->geometry();
    double cx = 0, cy = 0, n = 0;
    for (int r = 0; r < g.rows; ++r)
      for (int c = 0; c < g.columns; ++c)
        if (site->classes()(r, c) == 4) {
          auto p = g.centreOf({r, c});
          cx += p.x();
          cy += p.y();
          ++n;
        }
    std::cerr << "crust centroid " << cx / n << "," << cy / n << " n " << n << "\n";
    const auto xi = *rec.columnIndex("x_m"), yi = *rec.columnIndex("y_m");
    int on = 0;
    for (Eigen::Index i = 0; i < rec.sampleCount(); i += 10)
      on += site->classAt({rec.values(xi, i), rec.values(yi, i)}) == 4;
    std::cerr << "on crust (every 10th) " << on << " x " << rec.values.row(xi).minCoeff() << ".."
              << rec.values.row(xi).maxCoeff() << " y " << rec.values.row(yi).minCoeff() << ".."
              << rec.values.row(yi).maxCoeff() << "\n";
    int hist[6] = {0};
    for (int r = 0; r < g.rows; r += 8) {
      for (int c = 0; c < g.columns; c += 4) std::cerr << site->classes()(r, c);
      std::cerr << "\n";
    }
    (void)hist;
  }
  const auto effort = *rec.columnIndex("wheel0_effort");
  double sum[2] = {0, 0};
  int n[2] = {0, 0};
  for (Eigen::Index i = 0; i < rec.sampleCount(); ++i)
    sum[rec.labels[i]] += rec.values(effort, i), ++n[rec.labels[i]];
  ASSERT_GT(n[0], 0);
  ASSERT_GT(n[1], 0);
  EXPECT_GT(sum[1] / n[1], sum[0] / n[0]);
}

TEST(Rover, StopsAreIdleGapsWithStillWheels) {
  SiteOptions so;
  so.width_m = so.height_m = 60;
  auto site = Site::generate(so);
  ASSERT_TRUE(site.ok());
  RoverOptions ro;
  ro.stop_probability = 1.0;  // stop at every intermediate waypoint
  ro.random_stops_per_min = 0;
  ro.stop_min_s = ro.stop_max_s = 3;
  const auto rec = simulateTraverse(*site, {{-20, -20}, {20, -20}, {20, 20}}, ro);
  const auto speed = *rec.columnIndex("wheel0_speed");
  // The longest run with the wheel (nearly) still lasts about the 3-s stop.
  Eigen::Index run = 0, longest = 0;
  for (Eigen::Index i = 0; i < rec.sampleCount(); ++i) {
    run = std::abs(rec.values(speed, i)) < 0.3 ? run + 1 : 0;
    longest = std::max(longest, run);
  }
  EXPECT_GT(longest, 200);
  EXPECT_LT(longest, 400);
}

TEST(Site, BoundariesBlendAndGravelIsAThirdClass) {
  SiteOptions so;
  so.width_m = so.height_m = 80;
  so.gravel_fraction = 0.3;
  auto site = Site::generate(so);
  ASSERT_TRUE(site.ok());
  EXPECT_EQ(site->classNames(), (std::vector<std::string>{"rock", "sand", "gravel"}));
  const auto& c = site->classes();
  const double rock = (c.array() == Site::kRock).cast<double>().sum(),
               gravel = (c.array() == Site::kGravel).cast<double>().sum();
  EXPECT_NEAR(gravel / (rock + gravel), 0.3, 0.03);
  int blended = 0, consistent = 0, cells = 0;
  const auto& g = site->geometry();
  for (int r = 0; r < g.rows; ++r) {
    for (int col = 0; col < g.columns; ++col) {
      const double u = site->sandinessAt(g.centreOf({r, col}));
      ASSERT_GE(u, 0.0);
      ASSERT_LE(u, 1.0);
      blended += u > 0.2 && u < 0.8;
      if (c(r, col) != Site::kGravel)
        consistent += (u > 0.5) == (c(r, col) == Site::kSand), ++cells;
    }
  }
  EXPECT_GT(blended, 0) << "some boundaries should be smooth";
  EXPECT_EQ(consistent, cells) << "the hard label is where sandiness crosses 0.5";
}

// Five classes, as some robots' logs have: bedrock carved out of the rock that gravel left and
// crust out of the sand, each from its own field, leaving every other cell as it was.
TEST(Site, BedrockAndCrustAreFurtherClassesCarvedOutOfRockAndSand) {
  SiteOptions three;
  three.width_m = three.height_m = 80;
  three.gravel_fraction = 0.3;
  SiteOptions five = three;
  five.bedrock_fraction = 0.3;
  five.crust_fraction = 0.25;
  auto before = Site::generate(three), site = Site::generate(five);
  ASSERT_TRUE(before.ok() && site.ok());
  EXPECT_EQ(site->classNames(),
            (std::vector<std::string>{"rock", "sand", "gravel", "bedrock", "crust"}));
  const auto& was = before->classes();
  const auto& now = site->classes();
  Eigen::Array<double, 5, 1> cells = Eigen::Array<double, 5, 1>::Zero();
  const auto& g = site->geometry();
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const int label = now(r, c);
      ++cells[label];
      EXPECT_EQ(site->terrainAt(g.centreOf({r, c})), label) << "labels are the kinds here";
      const int expected_before = label == 3 ? Site::kRock : label == 4 ? Site::kSand : label;
      ASSERT_EQ(was(r, c), expected_before)
          << "only rock and sand cells change, at " << r << "," << c;
    }
  }
  EXPECT_NEAR(cells[3] / (cells[0] + cells[3]), 0.3, 0.03) << "bedrock: of the rock gravel left";
  EXPECT_NEAR(cells[4] / (cells[1] + cells[4]), 0.25, 0.03) << "crust: of the sand";

  // Without gravel, bedrock is label 2: labels index the classes the site has.
  SiteOptions no_gravel = five;
  no_gravel.gravel_fraction = 0;
  auto four = Site::generate(no_gravel);
  ASSERT_TRUE(four.ok());
  EXPECT_EQ(four->classNames(), (std::vector<std::string>{"rock", "sand", "bedrock", "crust"}));
  int checked = 0;
  for (int r = 0; r < g.rows; r += 3) {
    for (int c = 0; c < g.columns; c += 3) {
      const Position p = g.centreOf({r, c});
      const int kind = four->terrainAt(p);
      const int label = four->classAt(p);
      EXPECT_EQ(label, kind == Site::kBedrock ? 2 : kind == Site::kCrust ? 3 : kind);
      checked += kind == Site::kBedrock;
    }
  }
  EXPECT_GT(checked, 0);

  SiteOptions bad = three;
  bad.crust_fraction = 1.0;
  const auto refused = Site::generate(bad);
  EXPECT_EQ(refused.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(refused.status().message().find("crust_fraction"), std::string::npos);
}

// What tells the two new classes apart: crust takes the most wheel effort and bedrock the
// least; bedrock's jolts fall between rock's and sand's.
TEST(Rover, CrustTakesTheMostEffortAndBedrockTheLeast) {
  SiteOptions so;
  so.width_m = so.height_m = 80;
  so.gravel_fraction = 0.3, so.bedrock_fraction = 0.4, so.crust_fraction = 0.4;
  auto site = Site::generate(so);
  ASSERT_TRUE(site.ok());
  // A route through the middle of one patch of each class, deep enough (3 m of the class all
  // round) that the rover drives on it for a while.
  const auto& g = site->geometry();
  const auto& labels = site->classes();
  std::vector<Position> route;
  for (int k = 0; k < 5; ++k) {
    bool found = false;
    for (int r = 20; r < g.rows - 20 && !found; r += 2) {
      for (int c = 20; c < g.columns - 20 && !found; c += 2) {
        found = (labels.block(r - 6, c - 6, 13, 13).array() == k).all();
        if (found) route.push_back(g.centreOf({r, c}));
      }
    }
    ASSERT_TRUE(found) << "no interior patch of class " << k;
  }
  RoverOptions ro;
  ro.noise_scale = 0.5;
  ro.stop_probability = 0;
  const auto rec = simulateTraverse(*site, route, ro);
  const auto effort = *rec.columnIndex("wheel0_effort"), speed = *rec.columnIndex("wheel0_speed");
  const auto az = *rec.columnIndex("az");
  std::vector<double> sum(5, 0), count(5, 0), shake(5, 0);
  for (Eigen::Index i = 1; i < rec.sampleCount(); ++i) {
    if (std::abs(rec.values(speed, i)) < 1.0) continue;  // moving only
    const auto k = static_cast<std::size_t>(rec.labels[i]);
    sum[k] += rec.values(effort, i), ++count[k];
    const double d = rec.values(az, i) - rec.values(az, i - 1);
    shake[k] += d * d;
  }
  for (std::size_t k = 0; k < 5; ++k) ASSERT_GT(count[k], 100) << "class " << k << " driven";
  const auto mean = [&](const std::vector<double>& v, std::size_t k) { return v[k] / count[k]; };
  for (std::size_t k : {0u, 1u, 2u}) {
    EXPECT_GT(mean(sum, 4), mean(sum, k)) << "crust against class " << k;
    EXPECT_LT(mean(sum, 3), mean(sum, k)) << "bedrock against class " << k;
  }
  // Sample-to-sample jolts: a slab shakes less than rough rock but strikes sharper than sand.
  EXPECT_LT(mean(shake, 3), mean(shake, 0));
  EXPECT_GT(mean(shake, 3), mean(shake, 1));
}

}  // namespace
}  // namespace regolith::sim
