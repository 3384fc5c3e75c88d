#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <octomap/ColorOcTree.h>

#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <random>

#include "regolith/mapping/Export.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/mapping/TerrainOctree.h"

namespace regolith::mapping {
namespace {

GeoFrame marsFrame() { return *GeoFrame::siteCentred("site", "IAU_2015:49900", 18.4447, 77.4508); }

TerrainMap smallMap() {
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.5;
  g.rows = g.columns = 40;
  return TerrainMap(g, marsFrame(), ClassCatalogue::rockAndSand());
}

TEST(GeoFrame, RoundTripsBelowAMillimetre) {
  for (const char* body : {"IAU_2015:49900", "IAU_2015:30100", "EPSG:4326"}) {
    auto f = GeoFrame::siteCentred("site", body, -20.0, 30.0);
    ASSERT_TRUE(f.ok()) << body << ": " << f.status();
    for (const Eigen::Vector2d& p :
         {Eigen::Vector2d(0, 0), Eigen::Vector2d(1234.5, -987.25), Eigen::Vector2d(-5e4, 3e4)}) {
      auto g = f->toGeographic(p);
      ASSERT_TRUE(g.ok());
      auto back = f->toMap(*g);
      ASSERT_TRUE(back.ok());
      EXPECT_LT((*back - p).norm(), 1e-3) << body;
    }
    auto origin = f->toGeographic({0, 0});
    EXPECT_NEAR(origin->latitude_deg, -20.0, 1e-9);
    EXPECT_NEAR(origin->longitude_deg, 30.0, 1e-9);
  }
}

TEST(GeoFrame, RejectsUnknownAndGeographicCrs) {
  EXPECT_EQ(GeoFrame::fromCrs("x", "EPSG:999999").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(GeoFrame::fromCrs("x", "EPSG:4326").status().code(),
            absl::StatusCode::kInvalidArgument);
  EXPECT_TRUE(GeoFrame::fromCrs("utm", "EPSG:32633").ok());
}

TEST(TerrainMap, FusesAlongTheTrackAndRaisesConfidence) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 1}, {2, 0, 1}};
  obs.probabilities = {0.1f, 0.9f};
  obs.predictive_entropy = 0.325f;
  auto r = map.fuse(obs);
  ASSERT_TRUE(r.ok()) << r.status();
  EXPECT_GT(r->cells_updated, 4);
  EXPECT_EQ(r->version, 1u);
  const auto s = map.snapshot();
  const Index on_track = *s->geometry().indexOf({1.1, 0.1});
  const Index far = *s->geometry().indexOf({8, 8});
  EXPECT_TRUE(s->observed(on_track));
  EXPECT_FALSE(s->observed(far));
  EXPECT_EQ(s->argmax(on_track), 1);
  EXPECT_GT(s->probability(on_track, 1), 0.5f);
  EXPECT_LT(s->epistemic(on_track), 1.0f);
  const float before = s->probability(on_track, 1);
  ASSERT_TRUE(map.fuse(obs).ok());
  EXPECT_GT(map.snapshot()->probability(on_track, 1), before)
      << "more agreeing evidence, more confident";
  EXPECT_NEAR(map.snapshot()->layer({LayerKind::kElevation},
                                    *cellsIn(s->geometry(), s->geometry().extent()))(
                  on_track.row, on_track.column),
              1.0f, 1e-5);
}

TEST(TerrainMap, SnapshotsAreImmutable) {
  auto map = smallMap();
  const auto before = map.snapshot();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 0}};
  obs.probabilities = {1.0f, 0.0f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const Index i = *before->geometry().indexOf({0.1, 0.1});
  EXPECT_FALSE(before->observed(i)) << "an old snapshot must not see later writes";
  EXPECT_TRUE(map.snapshot()->observed(i));
  EXPECT_EQ(before->version(), 0u);
}

TEST(TerrainMap, RejectsBadObservationsWithoutChangingTheMap) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 0}};
  obs.probabilities = {0.5f, 0.6f};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kInvalidArgument);
  obs.probabilities = {NAN, 1.0f};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kInvalidArgument);
  obs.probabilities = {0.5f, 0.5f, 0.0f};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kInvalidArgument);
  obs.probabilities = {0.5f, 0.5f};
  obs.track_m = {{500, 500, 0}};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kOutOfRange);
  obs.track_m = {{NAN, 0, 0}};
  EXPECT_EQ(map.fuse(obs).status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_EQ(map.snapshot()->version(), 0u);
  EXPECT_EQ(map.snapshot()->observedCells(), 0u);
}

TEST(Export, GeoTiffHasBandsCrsAndNodataAndReadsBack) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{-5, -5, 0}, {5, 5, 0}};
  obs.probabilities = {0.2f, 0.8f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  auto raster = rasterFromSnapshot(*s, s->geometry().extent(), {});
  ASSERT_TRUE(raster.ok());
  const auto path = (std::filesystem::temp_directory_path() / "regolith_export_test.tif").string();
  ASSERT_TRUE(writeGeoTiff(path, *raster).ok());

  GDALAllRegister();
  GDALDataset* ds = GDALDataset::Open(path.c_str(), GDAL_OF_RASTER);
  ASSERT_NE(ds, nullptr);
  EXPECT_EQ(ds->GetRasterCount(), 13);  // 11 layers + 2 class probabilities
  EXPECT_STREQ(ds->GetRasterBand(1)->GetDescription(), "cost");
  EXPECT_STREQ(ds->GetRasterBand(7)->GetDescription(), "classifier_entropy");
  EXPECT_STREQ(ds->GetRasterBand(11)->GetDescription(), "novelty");
  EXPECT_STREQ(ds->GetRasterBand(13)->GetDescription(), "probability/sand");
  int has_nodata = 0;
  EXPECT_TRUE(std::isnan(ds->GetRasterBand(1)->GetNoDataValue(&has_nodata)));
  EXPECT_TRUE(has_nodata);
  ASSERT_NE(ds->GetSpatialRef(), nullptr);
  double t[6];
  ds->GetGeoTransform(t);
  EXPECT_DOUBLE_EQ(t[0], -10);
  EXPECT_DOUBLE_EQ(t[3], 10);  // north edge
  EXPECT_DOUBLE_EQ(t[5], -0.5);
  GDALClose(ds);

  auto back = readGeoTiff(path);
  ASSERT_TRUE(back.ok());
  const Index i = *s->geometry().indexOf({0.1, 0.1});
  EXPECT_NEAR(back->bands[12].values(i.row, i.column), s->probability(i, 1), 1e-6);
  EXPECT_TRUE(std::isnan(back->bands[0].values(0, 39)));  // south-east corner never observed

  // gdalinfo, the tool GIS users reach for, opens it and sees the band names.
  const std::string cmd = "gdalinfo " + path + " 2>&1";
  FILE* pipe = popen(cmd.c_str(), "r");
  ASSERT_NE(pipe, nullptr);
  std::string out;
  char buf[512];
  while (fgets(buf, sizeof buf, pipe)) out += buf;
  EXPECT_EQ(pclose(pipe), 0) << out;
  EXPECT_NE(out.find("Description = entropy"), std::string::npos) << out;
  EXPECT_NE(out.find("NoData Value=nan"), std::string::npos) << out;
  EXPECT_NE(out.find("COMPRESSION=DEFLATE"), std::string::npos) << out;
  std::filesystem::remove(path);
}

TEST(Export, GeoTiffCodecsAreLosslessAndLevelsAreChecked) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{-5, -5, 0}, {5, 5, 0}};
  obs.probabilities = {0.3f, 0.7f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  auto raster = rasterFromSnapshot(*s, s->geometry().extent(), {});
  ASSERT_TRUE(raster.ok());
  const auto path = (std::filesystem::temp_directory_path() / "regolith_codec_test.tif").string();
  for (const auto& [name, level] : std::vector<std::pair<std::string, int>>{
           {"zstd", 0}, {"zstd", 9}, {"lzw", 0}, {"none", 0}, {"deflate", 6}}) {
    auto codec = parseTiffCompression(name);
    ASSERT_TRUE(codec.ok()) << name;
    for (bool cog : {false, true}) {
      const GeoTiffOptions options{*codec, level};
      ASSERT_TRUE((cog ? writeCloudOptimisedGeoTiff(path, *raster, options)
                       : writeGeoTiff(path, *raster, options))
                      .ok())
          << name;
      GDALAllRegister();
      GDALDataset* ds = GDALDataset::Open(path.c_str(), GDAL_OF_RASTER);
      ASSERT_NE(ds, nullptr);
      const char* written = ds->GetMetadataItem("COMPRESSION", "IMAGE_STRUCTURE");
      if (*codec == TiffCompression::kNone) {
        EXPECT_EQ(written, nullptr) << name;
      } else {
        ASSERT_NE(written, nullptr) << name;
        EXPECT_EQ(std::string(written), tiffCompressionName(*codec)) << name;
      }
      GDALClose(ds);
      auto back = readGeoTiff(path);
      ASSERT_TRUE(back.ok()) << name;
      for (std::size_t b = 0; b < raster->bands.size(); ++b) {
        const auto& a = raster->bands[b].values;
        const auto& c = back->bands[b].values;
        ASSERT_EQ((a.array() == c.array() || (a.array().isNaN() && c.array().isNaN())).count(),
                  a.size())
            << name << " band " << raster->bands[b].name;
      }
    }
  }
  // A full disk is an error, not a silently truncated file.
  if (std::filesystem::exists("/dev/full")) {
    const auto full = writeGeoTiff("/dev/full", *raster);
    EXPECT_EQ(full.code(), absl::StatusCode::kDataLoss) << full;
  }
  EXPECT_EQ(parseTiffCompression("jpeg").status().code(), absl::StatusCode::kInvalidArgument);
  for (const GeoTiffOptions bad :
       {GeoTiffOptions{TiffCompression::kDeflate, 13}, GeoTiffOptions{TiffCompression::kZstd, 23},
        GeoTiffOptions{TiffCompression::kLzw, 3}, GeoTiffOptions{TiffCompression::kDeflate, -1}}) {
    const auto status = writeGeoTiff(path, *raster, bad);
    EXPECT_EQ(status.code(), absl::StatusCode::kInvalidArgument) << status;
    EXPECT_NE(status.message().find("compression level"), std::string::npos) << status;
  }
  std::filesystem::remove(path);
}

TEST(Export, PngAndOctomapAreWritten) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 0.5}, {3, 0, 0.6}};
  obs.probabilities = {0.9f, 0.1f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  const auto dir = std::filesystem::temp_directory_path();
  ASSERT_TRUE(writePreviewPng((dir / "regolith_test.png").string(), *s, s->geometry().extent(),
                              PreviewKind::kClass)
                  .ok());
  ASSERT_TRUE(writeOctomap((dir / "regolith_test.ot").string(), *s, s->geometry().extent()).ok());
  EXPECT_GT(std::filesystem::file_size(dir / "regolith_test.png"), 100u);
  EXPECT_GT(std::filesystem::file_size(dir / "regolith_test.ot"), 100u);
  // Stock OctoMap reads it back as a ColorOcTree with the class colour on the observed cells.
  std::unique_ptr<octomap::AbstractOcTree> tree(
      octomap::AbstractOcTree::read((dir / "regolith_test.ot").string()));
  ASSERT_NE(tree, nullptr);
  auto* color = dynamic_cast<octomap::ColorOcTree*>(tree.get());
  ASSERT_NE(color, nullptr) << tree->getTreeType();
  const auto* node = color->search(1.1, 0.1, 0.55);
  ASSERT_NE(node, nullptr);
  EXPECT_TRUE(color->isNodeOccupied(node));
  const auto rock = classColour(0);
  EXPECT_EQ(node->getColor(), octomap::ColorOcTreeNode::Color(rock[0], rock[1], rock[2]));
  EXPECT_GT(color->getNumLeafNodes(), 4u);
  EXPECT_EQ(cellsIn(s->geometry(), {{100, 100}, {200, 200}}).status().code(),
            absl::StatusCode::kOutOfRange);

  // Coloured by cost instead: the same cells, a different colour than the class palette's.
  ASSERT_TRUE(writeOctomap((dir / "regolith_cost.ot").string(), *s, s->geometry().extent(),
                           OctreeColouring::kCost)
                  .ok());
  std::unique_ptr<octomap::AbstractOcTree> cost_tree(
      octomap::AbstractOcTree::read((dir / "regolith_cost.ot").string()));
  auto* cost = dynamic_cast<octomap::ColorOcTree*>(cost_tree.get());
  ASSERT_NE(cost, nullptr);
  const auto* cost_node = cost->search(1.1, 0.1, 0.55);
  ASSERT_NE(cost_node, nullptr);
  EXPECT_NE(cost_node->getColor(), node->getColor());
}

TEST(Export, OctreesOfNothingAreRefusedNotCrashed) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 0.5}, {3, 0, 0.6}};
  obs.probabilities = {0.9f, 0.1f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  const Region empty{{-9, -9}, {-7, -7}};  // far from the track
  const auto path = (std::filesystem::temp_directory_path() / "regolith_empty.ot").string();
  for (auto colouring : {OctreeColouring::kClass, OctreeColouring::kCost}) {
    const auto st = writeOctomap(path, *s, empty, colouring);
    EXPECT_EQ(st.code(), absl::StatusCode::kFailedPrecondition) << st;
    EXPECT_NE(st.message().find("no observed cells"), std::string::npos) << st;
  }
  EXPECT_EQ(writeTerrainOctree(path, *s, empty).code(), absl::StatusCode::kFailedPrecondition);
  const auto blank = smallMap().snapshot();  // nothing fused anywhere
  EXPECT_EQ(writeOctomap(path, *blank, blank->geometry().extent()).code(),
            absl::StatusCode::kFailedPrecondition);
}

TEST(Grid, RegionBoundsOfAnySizeBecomeTheRightCells) {
  GridGeometry g;
  g.origin_m = {-10, -10};
  g.resolution_m = 0.5;
  g.rows = g.columns = 40;
  // Far beyond int's range once divided by the resolution: clamped, never wrapped round.
  auto all = cellsIn(g, {{-1e12, -1e300}, {1e12, 1e300}});
  ASSERT_TRUE(all.ok()) << all.status();
  EXPECT_EQ(all->rows, 40);
  EXPECT_EQ(all->columns, 40);
  EXPECT_EQ(cellsIn(g, {{1e12, 1e12}, {2e12, 2e12}}).status().code(),
            absl::StatusCode::kOutOfRange);
  auto half = cellsIn(g, {{0, -1e15}, {1e15, 1e15}});
  ASSERT_TRUE(half.ok());
  EXPECT_EQ(half->column0, 20);
  EXPECT_EQ(half->columns, 20);
}

TEST(TerrainMap, FootprintBoundCoversWhatFuseWrites) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{-5, -5, 0}, {0, -4, 0}, {4, 3, 0}};
  obs.probabilities = {0.5f, 0.5f};
  auto fused = map.fuse(obs);
  ASSERT_TRUE(fused.ok());
  const auto bound = footprintCellBound(obs.track_m, map.options().footprint_radius_m, 0.5);
  EXPECT_GE(bound, static_cast<std::uint64_t>(fused->cells_updated));
  EXPECT_LT(bound, 4u * static_cast<std::uint64_t>(fused->cells_updated));  // and not loose
  EXPECT_EQ(footprintCellBound({}, 0.75, 0.5), 0u);
}

TEST(Export, TerrainOctreeCarriesTheEvidenceThroughAFile) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{0, 0, 0.5}, {3, 0, 0.6}};
  obs.probabilities = {0.9f, 0.1f};
  ASSERT_TRUE(map.fuse(obs).ok());
  obs.track_m = {{0, 2, 1.5}, {0, 4, 1.7}};  // a slope: higher ground to the north
  obs.probabilities = {0.2f, 0.8f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  const auto path = (std::filesystem::temp_directory_path() / "regolith_terrain.ot").string();
  ASSERT_TRUE(writeTerrainOctree(path, *s, s->geometry().extent()).ok());
  // OctoMap's own reader creates the registered type from the file.
  std::unique_ptr<octomap::AbstractOcTree> read(octomap::AbstractOcTree::read(path));
  ASSERT_NE(read, nullptr);
  auto* tree = dynamic_cast<TerrainOcTree*>(read.get());
  ASSERT_NE(tree, nullptr) << read->getTreeType();
  EXPECT_EQ(tree->getNumLeafNodes(), s->observedCells());
  // Every observed cell is a leaf at its altitude with exactly the map's evidence.
  int checked = 0;
  double sand_alpha = 0;
  for (int r = 0; r < s->geometry().rows; ++r) {
    for (int c = 0; c < s->geometry().columns; ++c) {
      if (!s->observed({r, c})) continue;
      const auto p = s->geometry().centreOf({r, c});
      const float z = s->layer({LayerKind::kElevation}, {r, c, 1, 1, {}})(0, 0);
      const auto* node = tree->search(p.x(), p.y(), z);
      ASSERT_NE(node, nullptr) << r << "," << c;
      ASSERT_EQ(node->classes(), 2);
      EXPECT_FLOAT_EQ(node->alpha(0), s->cells().get({r, c}, CellStore::kAlpha));
      EXPECT_FLOAT_EQ(node->alpha(1), s->cells().get({r, c}, CellStore::kAlpha + 1));
      EXPECT_FLOAT_EQ(node->observations(), s->cells().get({r, c}, CellStore::kCount));
      sand_alpha += node->alpha(1);
      ++checked;
    }
  }
  EXPECT_EQ(checked, static_cast<int>(s->observedCells()));
  // The root sums the evidence of the whole tree; the surface keeps its height.
  EXPECT_NEAR(tree->getRoot()->alpha(1), sand_alpha, 1e-3 * sand_alpha);
  double min_x, min_y, min_z, max_x, max_y, max_z;
  tree->getMetricMin(min_x, min_y, min_z);
  tree->getMetricMax(max_x, max_y, max_z);
  EXPECT_GT(max_z - min_z, 0.9);
}

}  // namespace
}  // namespace regolith::mapping

namespace regolith::mapping {
namespace {

// A 10 km x 10 km site at 0.25 m (40 000 x 40 000 cells): memory follows the ground driven.
TEST(TerrainMap, StorageIsSparseAndTiled) {
  GridGeometry g;
  g.origin_m = {-5000, -5000};
  g.resolution_m = 0.25;
  g.rows = g.columns = 40000;
  TerrainMap map(g, *GeoFrame::siteCentred("site", "IAU_2015:49900", 0, 0),
                 ClassCatalogue::rockAndSand());
  EXPECT_EQ(map.storageBytes(), 0u);
  TerrainObservation obs;
  obs.probabilities = {0.3f, 0.7f};
  for (int i = 0; i <= 100; ++i) obs.track_m.emplace_back(i * 1.0, 0.0, 0.0);  // 100 m
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  // ~100 m x 1.5 m of footprint touches a row or two of 8-m tiles, not 1.6 G cells.
  EXPECT_LE(s->cells().tileCount(), 40u);
  EXPECT_LT(map.storageBytes(), 40u * 64 * 1024);
  EXPECT_TRUE(s->observed(*g.indexOf({50.0, 0.0})));
  EXPECT_FALSE(s->observed(*g.indexOf({-4000.0, 3000.0})));
  EXPECT_NEAR(s->epistemic(*g.indexOf({-4000.0, 3000.0})), 1.0f, 1e-6);
}

TEST(TerrainMap, SnapshotsShareTilesUntilAWriteCopiesOne) {
  auto map = smallMap();
  TerrainObservation a;
  a.track_m = {{-8, -8, 0}, {8, -8, 0}};
  a.probabilities = {0.9f, 0.1f};
  a.end_time_ns = 1'000'000'000'000;
  ASSERT_TRUE(map.fuse(a).ok());
  const auto before = map.snapshot();
  const Index cell = *before->geometry().indexOf({0, -8});
  const float p_before = before->probability(cell, 0);
  TerrainObservation b = a;
  b.probabilities = {0.1f, 0.9f};
  b.end_time_ns = a.end_time_ns + 30'000'000'000;  // 30 s later
  ASSERT_TRUE(map.fuse(b).ok());
  const auto after = map.snapshot();
  EXPECT_FLOAT_EQ(before->probability(cell, 0), p_before) << "an old snapshot changed";
  EXPECT_LT(after->probability(cell, 0), p_before);
  const CellRange one{cell.row, cell.column, 1, 1, {}};
  EXPECT_NEAR(after->layer({LayerKind::kLastUpdate}, one)(0, 0), 30.0f, 1e-3);
  EXPECT_NEAR(before->layer({LayerKind::kLastUpdate}, one)(0, 0), 0.0f, 1e-3);
  EXPECT_NEAR(after->layer({LayerKind::kObservationCount}, one)(0, 0), 2.0f, 1e-6);
  EXPECT_TRUE(std::isnan(after->layer({LayerKind::kClassifierEntropy}, {0, 39, 1, 1, {}})(0, 0)));
  // Risk-adjusted cost: mean + one standard deviation over the classes (rock 0.3, sand 2.0).
  float p[2];
  after->probabilities(cell, p);
  const float mean = p[0] * 0.3f + p[1] * 2.0f;
  const float var = p[0] * 0.09f + p[1] * 4.0f - mean * mean;
  EXPECT_NEAR(after->layer({LayerKind::kRiskCost}, one)(0, 0), mean + std::sqrt(var), 1e-5);
}

// Every layer kind over a range that is not tile-aligned and large enough to be extracted by
// several threads, against each cell's raw planes: absent tiles, unobserved cells in written
// tiles and three classes included.
TEST(TerrainMap, LayersMatchEachCellsEvidenceOnEveryPath) {
  GridGeometry g;
  g.resolution_m = 0.25;
  g.rows = g.columns = 1100;
  ClassCatalogue catalogue({{"rock", 0.3, false}, {"sand", 2.0, false}, {"water", 9.0, true}});
  CellStore cells(3, 0.5f);
  std::mt19937 rng(7);
  std::uniform_real_distribution<float> u(0, 4);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      if ((r / CellStore::kTileSize + c / CellStore::kTileSize) % 7 == 3) continue;  // no tile
      if ((r * 31 + c) % 5 == 0) continue;  // unobserved cell in a written tile
      float* cell = cells.mutableCell({r, c});
      const auto at = [&](int p) -> float& { return cell[p * CellStore::kStride]; };
      at(CellStore::kCount) = 1 + (r + c) % 4;
      at(CellStore::kWeight) = 0.5f + u(rng);
      at(CellStore::kElevationSum) = u(rng);
      at(CellStore::kEntropySum) = u(rng);
      at(CellStore::kMutualInfoSum) = u(rng);
      at(CellStore::kLastUpdate) = u(rng) * 100;
      for (int k = 0; k < 3; ++k) at(CellStore::kAlpha + k) = 0.5f + u(rng);
    }
  }
  // A cell that is written but still unobserved (count 0) keeps the masking values.
  cells.mutableCell({600, 600});
  const MapSnapshot s(g, std::make_shared<GeoFrame>(marsFrame()), catalogue, 1,
                      std::make_shared<CellStore>(std::move(cells)));
  const std::vector<LayerRequest> requests = allLayers(3);
  const CellRange range{5, 7, 1090, 1081, {}};
  const auto layers = s.layers(requests, range);
  ASSERT_EQ(layers.size(), requests.size());
  const double costs[3] = {0.3, 2.0, 9.0};
  int checked = 0;
  for (int r = range.row0; r < range.row0 + range.rows; r += 3) {
    for (int c = range.column0; c < range.column0 + range.columns; c += 2) {
      const Index i{r, c};
      const auto plane = [&](int p) { return static_cast<double>(s.cells().get(i, p)); };
      const bool observed = plane(CellStore::kCount) > 0;
      double alpha[3], sum = 0;
      for (int k = 0; k < 3; ++k) sum += alpha[k] = plane(CellStore::kAlpha + k);
      double mean = 0, second = 0, entropy = 0;
      int best = 0;
      for (int k = 0; k < 3; ++k) {
        const double p = alpha[k] / sum;
        mean += p * costs[k], second += p * costs[k] * costs[k], entropy -= p * std::log(p);
        if (alpha[k] > alpha[best]) best = k;
      }
      const auto expected = [&](const LayerRequest& request) {
        switch (request.kind) {
          case LayerKind::kCost:
            return mean;
          case LayerKind::kRiskCost:
            return mean + std::sqrt(second - mean * mean);
          case LayerKind::kEntropy:
            return entropy;
          case LayerKind::kEpistemic:
            return 3 * 0.5 / sum;
          case LayerKind::kObservationCount:
            return plane(CellStore::kCount);
          case LayerKind::kArgmaxClass:
            return static_cast<double>(best);
          case LayerKind::kElevation:
            return plane(CellStore::kElevationSum) / plane(CellStore::kWeight);
          case LayerKind::kClassifierEntropy:
            return plane(CellStore::kEntropySum) / plane(CellStore::kCount);
          case LayerKind::kMutualInformation:
            return plane(CellStore::kMutualInfoSum) / plane(CellStore::kCount);
          case LayerKind::kLastUpdate:
            return plane(CellStore::kLastUpdate);
          case LayerKind::kNovelty:
            return plane(CellStore::kNovelWeight) / plane(CellStore::kWeight);
          case LayerKind::kClassProbability:
            return alpha[request.class_index] / sum;
        }
        return std::nan("");
      };
      for (std::size_t b = 0; b < requests.size(); ++b) {
        const float got = layers[b](r - range.row0, c - range.column0);
        const LayerKind kind = requests[b].kind;
        if (!observed) {
          if (kind == LayerKind::kObservationCount) {
            EXPECT_EQ(got, 0.f);
          } else if (kind == LayerKind::kEpistemic) {
            EXPECT_EQ(got, 1.f);
          } else {
            EXPECT_TRUE(std::isnan(got)) << s.layerName(requests[b]) << " at " << r << "," << c;
          }
          continue;
        }
        const double want = expected(requests[b]);
        ASSERT_NEAR(got, want, 2e-5 * std::max(1.0, std::abs(want)))
            << s.layerName(requests[b]) << " at " << r << "," << c;
        ++checked;
      }
    }
  }
  EXPECT_GT(checked, 100000);
  // One layer alone is the same as that layer among many.
  const Layer entropy_alone = s.layer({LayerKind::kEntropy}, range);
  EXPECT_TRUE(entropy_alone.cwiseEqual(layers[1]).count() + entropy_alone.array().isNaN().count() ==
              entropy_alone.size());
  // GDAL's order (north first, rows contiguous) holds the same values.
  for (std::size_t b : {std::size_t{0}, std::size_t{3}, requests.size() - 1}) {
    std::vector<float> north_up(static_cast<std::size_t>(range.rows) * range.columns);
    s.layerNorthUp(requests[b], range, north_up.data());
    int differ = 0;
    for (int r = 0; r < range.rows; ++r) {
      for (int c = 0; c < range.columns; ++c) {
        const float a = layers[b](r, c);
        const float n = north_up[static_cast<std::size_t>(range.rows - 1 - r) * range.columns + c];
        differ += !(a == n || (std::isnan(a) && std::isnan(n)));
      }
    }
    EXPECT_EQ(differ, 0) << s.layerName(requests[b]);
  }
}

}  // namespace
}  // namespace regolith::mapping

namespace regolith::mapping {
namespace {

std::string run(const std::string& cmd) {
  std::string out;
  FILE* pipe = popen((cmd + " 2>&1").c_str(), "r");
  char buf[4096];
  while (pipe && fgets(buf, sizeof buf, pipe)) out += buf;
  if (pipe) pclose(pipe);
  return out;
}

TEST(Export, CloudOptimisedGeoTiffIsACogWithTheSameBands) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{-9, -9, 0}, {9, 9, 0}};
  obs.probabilities = {0.3f, 0.7f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  auto raster = rasterFromSnapshot(*s, s->geometry().extent(), {});
  ASSERT_TRUE(raster.ok());
  const auto path = (std::filesystem::temp_directory_path() / "regolith_cog_test.tif").string();
  ASSERT_TRUE(writeCloudOptimisedGeoTiff(path, *raster).ok());
  const auto info = run("gdalinfo " + path);
  EXPECT_NE(info.find("LAYOUT=COG"), std::string::npos) << info;
  EXPECT_NE(info.find("COMPRESSION=DEFLATE"), std::string::npos);
  EXPECT_NE(info.find("Description = probability/sand"), std::string::npos);
  EXPECT_NE(info.find("REGOLITH_CLASSES=rock,sand"), std::string::npos);
  auto back = readSnapshotGeoTiff(path);  // plannable like the plain GeoTIFF
  ASSERT_TRUE(back.ok()) << back.status();
  const Index i = *s->geometry().indexOf({0.1, 0.1});
  EXPECT_NEAR((*back)->probability(i, 1), s->probability(i, 1), 1e-5);
  std::filesystem::remove(path);
}

TEST(Export, PreviewPngsCarryALegend) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = {{-9, -9, 0}, {9, 9, 0}};
  obs.probabilities = {0.3f, 0.7f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  for (auto kind : {PreviewKind::kClass, PreviewKind::kCost, PreviewKind::kEntropy}) {
    const auto path = (std::filesystem::temp_directory_path() /
                       ("regolith_preview_" + std::to_string(static_cast<int>(kind)) + ".png"))
                          .string();
    ASSERT_TRUE(writePreviewPng(path, *s, s->geometry().extent(), kind).ok());
    const auto info = run("gdalinfo " + path);
    EXPECT_NE(info.find("Size is 40, 64"), std::string::npos) << "40 map rows + 24 legend rows\n"
                                                              << info;
    EXPECT_NE(info.find("REGOLITH_LEGEND="), std::string::npos) << info;
    std::ifstream legend(path + ".legend.json");
    std::string text((std::istreambuf_iterator<char>(legend)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find(kind == PreviewKind::kClass ? "\"sand\"" : "\"ramp\""), std::string::npos)
        << text;
    std::filesystem::remove(path);
    std::filesystem::remove(path + ".legend.json");
  }
}

}  // namespace
}  // namespace regolith::mapping

namespace regolith::mapping {
namespace {

// Orbital imagery says the east half is sand: the prior shows where the rover never drove, and
// the rover's evidence overturns it where it did.
TEST(PriorMap, ImportsProbabilityOrCostBandsAndEvidenceRefinesThem) {
  auto map = smallMap();  // 40 x 40 cells of 0.5 m from (-10, -10), rock 0.3 / sand 2.0
  RasterSet prior;
  prior.geometry = map.geometry();
  prior.crs_wkt = map.frame().wkt();
  NamedBand cost{"cost", "", Layer::Constant(40, 40, 0.3f)};
  cost.values.rightCols(20).setConstant(2.0f);  // east: sand
  cost.values(0, 0) = std::numeric_limits<float>::quiet_NaN();
  prior.bands.push_back(cost);
  const auto path = (std::filesystem::temp_directory_path() / "regolith_prior.tif").string();
  ASSERT_TRUE(writeGeoTiff(path, prior).ok());
  auto cells = importPriorGeoTiff(map, path, 4.0f);
  ASSERT_TRUE(cells.ok()) << cells.status();
  EXPECT_EQ(*cells, 40u * 40u - 1);
  auto s = map.snapshot();
  const Index east = *s->geometry().indexOf({7, 3}), west = *s->geometry().indexOf({-7, 3});
  EXPECT_FALSE(s->observed(east));
  EXPECT_GT(s->probability(east, 1), 0.99f);
  EXPECT_GT(s->probability(west, 0), 0.99f);
  EXPECT_NEAR(s->expectedCost(east), 2.0f, 0.01f);
  EXPECT_NEAR(s->probability({0, 0}, 0), 0.5f, 1e-6) << "NaN keeps the uniform prior";

  // Confident rock evidence on the east side overturns the sand prior.
  TerrainObservation obs;
  obs.track_m = {{6, 3, 0}, {8, 3, 0}};
  obs.probabilities = {0.99f, 0.01f};
  for (int i = 0; i < 10; ++i) ASSERT_TRUE(map.fuse(obs).ok());
  EXPECT_GT(map.snapshot()->probability(east, 0), 0.5f);
  EXPECT_EQ(importPriorGeoTiff(map, path, 1.0f).status().code(),
            absl::StatusCode::kFailedPrecondition)
      << "a prior comes before the evidence";

  // Another CRS, or no usable band, is refused.
  auto fresh = smallMap();
  prior.crs_wkt = GeoFrame::fromCrs("utm", "EPSG:32633")->wkt();
  ASSERT_TRUE(writeGeoTiff(path, prior).ok());
  EXPECT_EQ(importPriorGeoTiff(fresh, path, 1.0f).status().code(),
            absl::StatusCode::kFailedPrecondition);
  prior.crs_wkt = fresh.frame().wkt();
  prior.bands[0].name = "brightness";
  ASSERT_TRUE(writeGeoTiff(path, prior).ok());
  EXPECT_EQ(importPriorGeoTiff(fresh, path, 1.0f).status().code(),
            absl::StatusCode::kInvalidArgument);
  std::filesystem::remove(path);
}

}  // namespace
}  // namespace regolith::mapping
