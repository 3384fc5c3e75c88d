#include <gdal_priv.h>
#include <gtest/gtest.h>
#include <octomap/ColorOcTree.h>

#include <algorithm>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <memory>
#include <nlohmann/json.hpp>

#include "MapFixtures.h"
#include "absl/strings/str_cat.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/TerrainOctree.h"

namespace regolith::mapping {
namespace {

using fixtures::marsFrame;
using fixtures::smallMap;

std::string run(const std::string& cmd) {
  std::string out;
  FILE* pipe = popen((cmd + " 2>&1").c_str(), "r");
  char buf[4096];
  while (pipe && fgets(buf, sizeof buf, pipe)) out += buf;
  if (pipe) pclose(pipe);
  return out;
}

// The small Mars map after one estimate along `track` [m]; null when the fusion failed.
std::shared_ptr<const MapSnapshot> fusedSnapshot(std::vector<Eigen::Vector3d> track,
                                                 std::vector<float> probabilities) {
  auto map = smallMap();
  TerrainObservation obs;
  obs.track_m = std::move(track);
  obs.probabilities = std::move(probabilities);
  if (!map.fuse(obs).ok()) return nullptr;
  return map.snapshot();
}

TEST(Export, GeoTiffHasBandsCrsAndNodataAndReadsBack) {
  const auto s = fusedSnapshot({{-5, -5, 0}, {5, 5, 0}}, {0.2f, 0.8f});
  ASSERT_NE(s, nullptr);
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
  const auto s = fusedSnapshot({{-5, -5, 0}, {5, 5, 0}}, {0.3f, 0.7f});
  ASSERT_NE(s, nullptr);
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
  const auto s = fusedSnapshot({{0, 0, 0.5}, {3, 0, 0.6}}, {0.9f, 0.1f});
  ASSERT_NE(s, nullptr);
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
  const auto s = fusedSnapshot({{0, 0, 0.5}, {3, 0, 0.6}}, {0.9f, 0.1f});
  ASSERT_NE(s, nullptr);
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

TEST(Export, CloudOptimisedGeoTiffIsACogWithTheSameBands) {
  const auto s = fusedSnapshot({{-9, -9, 0}, {9, 9, 0}}, {0.3f, 0.7f});
  ASSERT_NE(s, nullptr);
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

// A track across a map bigger than one COG block: overviews keep the track (the mean of the
// observed cells under each overview cell), and the class band's overviews hold classes.
TEST(Export, CogOverviewsAverageFloatBandsAndTakeTheModeOfClasses) {
  GridGeometry g;
  g.origin_m = {-150, -150};
  g.resolution_m = 0.5;
  g.rows = g.columns = 600;
  TerrainMap map(g, marsFrame(), ClassCatalogue::rockAndSand());
  for (int k = 0; k < 20; ++k) {  // a long diagonal track, half rock, half sand
    TerrainObservation obs;
    obs.track_m = {{-140.0 + 14 * k, -140.0 + 14 * k, 0}, {-126.0 + 14 * k, -126.0 + 14 * k, 0}};
    obs.probabilities = k < 10 ? std::vector<float>{0.9f, 0.1f} : std::vector<float>{0.2f, 0.8f};
    obs.predictive_entropy = 0.3f;
    ASSERT_TRUE(map.fuse(obs).ok());
  }
  const auto s = map.snapshot();
  auto raster = rasterFromSnapshot(*s, s->geometry().extent(), {});
  ASSERT_TRUE(raster.ok());
  const auto path = (std::filesystem::temp_directory_path() / "regolith_cog_ovr_test.tif").string();
  ASSERT_TRUE(writeCloudOptimisedGeoTiff(path, *raster).ok());
  GDALAllRegister();
  GDALDatasetUniquePtr ds(GDALDataset::Open(path.c_str(), GDAL_OF_RASTER));
  ASSERT_NE(ds, nullptr);
  const auto bandNamed = [&](const std::string& name) -> GDALRasterBand* {
    for (int b = 1; b <= ds->GetRasterCount(); ++b) {
      if (ds->GetRasterBand(b)->GetDescription() == name) return ds->GetRasterBand(b);
    }
    return nullptr;
  };
  GDALRasterBand* cost = bandNamed("cost");
  GDALRasterBand* cls = bandNamed("argmax_class");
  ASSERT_TRUE(cost && cls);
  ASSERT_EQ(cost->GetOverviewCount(), 2);  // 600 -> 300 -> 150 cells: the last fits a block
  EXPECT_STREQ(cls->GetMetadataItem("CLASS_NAMES"), "rock,sand");
  const auto read = [](GDALRasterBand* b) {
    std::vector<float> v(static_cast<std::size_t>(b->GetXSize()) * b->GetYSize());
    EXPECT_EQ(b->RasterIO(GF_Read, 0, 0, b->GetXSize(), b->GetYSize(), v.data(), b->GetXSize(),
                          b->GetYSize(), GDT_Float32, 0, 0),
              CE_None);
    return v;
  };
  const auto observed = [](const std::vector<float>& v) {
    return std::count_if(v.begin(), v.end(), [](float x) { return std::isfinite(x); });
  };
  const auto full = observed(read(cost)), half = observed(read(cost->GetOverview(0)));
  ASSERT_GT(full, 1000);
  // Nearest keeps one cell in four (a quarter of the track); the mean keeps every overview cell
  // that holds any observed cell: at least a third of the track's cells at half resolution.
  EXPECT_GT(half, full / 3) << full << " cells at full resolution, " << half << " at half";
  for (int level = 0; level < cls->GetOverviewCount(); ++level) {
    for (float v : read(cls->GetOverview(level))) {
      if (std::isfinite(v)) {
        EXPECT_TRUE(v == 0.f || v == 1.f) << "class " << v << " at level " << level;
      }
    }
  }
  ds.reset();
  std::filesystem::remove(path);
  std::filesystem::remove(path + ".aux.xml");
}

TEST(Export, PreviewPngsCarryALegend) {
  const auto s = fusedSnapshot({{-9, -9, 0}, {9, 9, 0}}, {0.3f, 0.7f});
  ASSERT_NE(s, nullptr);
  for (auto kind : {PreviewKind::kClass, PreviewKind::kCost, PreviewKind::kEntropy}) {
    const auto path = (std::filesystem::temp_directory_path() /
                       ("regolith_preview_" + std::to_string(static_cast<int>(kind)) + ".png"))
                          .string();
    ASSERT_TRUE(writePreviewPng(path, *s, s->geometry().extent(), kind).ok());
    const auto info = run("gdalinfo " + path);
    // The track spans the map: nothing to crop; 40 cells upscaled 13 times to 520 px, and
    // 44 legend rows under them (a gap, the strip, a row of labels).
    EXPECT_NE(info.find("Size is 520, 564"), std::string::npos) << info;
    // The labels are drawn: dark text on the white label row (the 18 rows at the bottom).
    GDALAllRegister();
    GDALDatasetUniquePtr png(GDALDataset::Open(path.c_str(), GDAL_OF_RASTER));
    ASSERT_NE(png, nullptr);
    std::vector<std::uint8_t> red(520 * 18);
    ASSERT_EQ(png->GetRasterBand(1)->RasterIO(GF_Read, 0, 564 - 18, 520, 18, red.data(), 520, 18,
                                              GDT_Byte, 0, 0),
              CE_None);
    const auto inked = std::count_if(red.begin(), red.end(), [](std::uint8_t v) { return v < 128; });
    EXPECT_GT(inked, 40) << "label text in the legend";
    EXPECT_LT(inked, 520 * 18 / 2) << "text, not a filled row";
    EXPECT_NE(info.find("REGOLITH_LEGEND="), std::string::npos) << info;
    std::ifstream legend(path + ".legend.json");
    std::string text((std::istreambuf_iterator<char>(legend)), std::istreambuf_iterator<char>());
    EXPECT_NE(text.find(kind == PreviewKind::kClass ? "\"sand\"" : "\"ramp\""), std::string::npos)
        << text;
    std::filesystem::remove(path);
    std::filesystem::remove(path + ".legend.json");
  }
}

TEST(Export, PreviewPngsCropToTheObservedCellsAndUpscaleThem) {
  GridGeometry g;
  g.origin_m = {-100, -100};
  g.resolution_m = 0.5;
  g.rows = g.columns = 400;
  TerrainMap map(g, marsFrame(), ClassCatalogue::rockAndSand());
  TerrainObservation obs;
  obs.track_m = {{10, 10, 0}, {20, 12, 0}};  // a 10-m track in a 200-m map
  obs.probabilities = {0.2f, 0.8f};
  ASSERT_TRUE(map.fuse(obs).ok());
  const auto s = map.snapshot();
  const auto path = (std::filesystem::temp_directory_path() / "regolith_crop.png").string();
  ASSERT_TRUE(writePreviewPng(path, *s, s->geometry().extent(), PreviewKind::kClass).ok());
  std::ifstream in(path + ".legend.json");
  const auto legend = nlohmann::json::parse(in);
  EXPECT_TRUE(legend["cropped_to_observed"].get<bool>());
  const auto extent = legend["extent_m"].get<std::vector<double>>();
  ASSERT_EQ(extent.size(), 4u);
  EXPECT_LT(extent[0], 9.5);  // the track with a margin around it, not the whole map
  EXPECT_GT(extent[2], 20.5);
  EXPECT_LT(extent[2] - extent[0], 30);
  const int scale = legend["pixels_per_cell"].get<int>();
  EXPECT_GT(scale, 4);  // a 1-2 cell track becomes several pixels wide
  const auto info = run("gdalinfo " + path);
  const int cells = static_cast<int>(std::lround((extent[2] - extent[0]) / g.resolution_m));
  EXPECT_NE(info.find(absl::StrCat("Size is ", cells * scale)), std::string::npos) << info;
  std::filesystem::remove(path);
  std::filesystem::remove(path + ".legend.json");
}

}  // namespace
}  // namespace regolith::mapping
