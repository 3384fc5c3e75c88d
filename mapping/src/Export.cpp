// GeoTIFF and COG exports: snapshot layers as float bands, north up, with metadata.
#include "regolith/mapping/Export.h"

#include <cpl_string.h>
#include <gdal_priv.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <nlohmann/json.hpp>

#include "GdalSupport.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_join.h"
#include "absl/strings/str_split.h"

namespace regolith::mapping {

std::array<std::uint8_t, 3> classColour(int k) {
  // Saturated enough to read at a glance; rock slate, sand amber.
  static constexpr std::array<std::array<std::uint8_t, 3>, 8> palette = {{{96, 104, 128},
                                                                          {232, 160, 32},
                                                                          {60, 140, 60},
                                                                          {70, 110, 200},
                                                                          {180, 60, 60},
                                                                          {150, 90, 170},
                                                                          {60, 170, 170},
                                                                          {230, 230, 80}}};
  return palette[static_cast<std::size_t>(k) % palette.size()];
}

std::vector<LayerRequest> allLayers(int classes) {
  std::vector<LayerRequest> layers = {{LayerKind::kCost},
                                      {LayerKind::kEntropy},
                                      {LayerKind::kEpistemic},
                                      {LayerKind::kObservationCount},
                                      {LayerKind::kArgmaxClass},
                                      {LayerKind::kElevation},
                                      {LayerKind::kClassifierEntropy},
                                      {LayerKind::kMutualInformation},
                                      {LayerKind::kLastUpdate},
                                      {LayerKind::kRiskCost},
                                      {LayerKind::kNovelty}};
  for (int k = 0; k < classes; ++k) layers.push_back({LayerKind::kClassProbability, k});
  return layers;
}

namespace {

// A snapshot's raster without the band values: geometry, CRS, band names and units, metadata.
absl::StatusOr<RasterSet> rasterHeader(const MapSnapshot& snapshot, const CellRange& range,
                                       const std::vector<LayerRequest>& layers) {
  RasterSet out;
  out.geometry = range.geometry;
  out.crs_wkt = snapshot.frame().wkt();
  for (const auto& request : layers) {
    if (request.kind == LayerKind::kClassProbability &&
        (request.class_index < 0 || request.class_index >= snapshot.classes())) {
      return absl::InvalidArgumentError(absl::StrCat("class_index ", request.class_index,
                                                     " is not in [0, ", snapshot.classes(), ")"));
    }
    NamedBand band;
    band.name = snapshot.layerName(request);
    switch (request.kind) {
      case LayerKind::kEntropy:
      case LayerKind::kClassifierEntropy:
      case LayerKind::kMutualInformation:
        band.unit = "nats";
        break;
      case LayerKind::kElevation:
        band.unit = "m";
        break;
      case LayerKind::kLastUpdate:
        band.unit = "s";
        break;
      case LayerKind::kArgmaxClass:
        for (const auto& c : snapshot.catalogue().classes()) band.categories.push_back(c.name);
        break;
      default:
        break;
    }
    out.bands.push_back(std::move(band));
  }
  out.metadata["REGOLITH_FRAME"] = snapshot.frame().name();
  out.metadata["REGOLITH_MAP_VERSION"] = std::to_string(snapshot.version());
  std::string classes;
  for (const auto& c : snapshot.catalogue().classes())
    classes += (classes.empty() ? "" : ",") + c.name;
  out.metadata["REGOLITH_CLASSES"] = classes;
  std::string costs, lethal;
  for (const auto& c : snapshot.catalogue().classes()) {
    // Round-trip precision: an offline plan on the export prices cells exactly as the server.
    costs += (costs.empty() ? "" : ",") + absl::StrFormat("%.17g", c.cost);
    lethal += (lethal.empty() ? "" : ",") + std::string(c.lethal ? "1" : "0");
  }
  out.metadata["REGOLITH_CLASS_COSTS"] = costs;
  out.metadata["REGOLITH_CLASS_LETHAL"] = lethal;
  out.metadata["REGOLITH_PRIOR_ALPHA"] = std::to_string(snapshot.priorAlpha());
  out.metadata["REGOLITH_TIME_EPOCH_S"] = absl::StrFormat("%.3f", snapshot.timeEpochS());
  return out;
}

// What a snapshot export writes: the header, the cells, the layers (all when none asked), the
// prior of never-observed cells (full exports of maps with one) and the caller's extra bands.
struct SnapshotBands {
  RasterSet header;
  CellRange range;
  std::vector<LayerRequest> layers;
  std::vector<LayerRequest> prior;  // kEpistemic, then each kClassProbability
  const ExportExtras* extras = nullptr;
};

absl::StatusOr<SnapshotBands> snapshotBands(const MapSnapshot& snapshot, const Region& region,
                                            std::vector<LayerRequest> layers,
                                            const ExportExtras* extras = nullptr) {
  auto range = cellsIn(snapshot.geometry(), region);
  if (!range.ok()) return range.status();
  const bool full = layers.empty();
  if (full) layers = allLayers(snapshot.classes());
  auto header = rasterHeader(snapshot, *range, layers);
  if (!header.ok()) return header.status();
  SnapshotBands out{*std::move(header), *range, std::move(layers), {}, extras};
  if (full && snapshot.hasPriorEvidence(*range)) {
    out.prior.push_back({LayerKind::kEpistemic});
    for (int k = 0; k < snapshot.classes(); ++k)
      out.prior.push_back({LayerKind::kClassProbability, k});
    for (const auto& request : out.prior)
      out.header.bands.push_back({"prior/" + snapshot.layerName(request), "", {}});
    out.header.metadata["REGOLITH_PRIOR_BANDS"] = "1";
  }
  if (extras) {
    const auto& g = snapshot.geometry();
    for (const auto& band : extras->bands) {
      if (band.values.rows() != g.rows || band.values.cols() != g.columns) {
        return absl::InvalidArgumentError(
            absl::StrCat("extra band '", band.name, "' does not match the map's grid"));
      }
      out.header.bands.push_back({band.name, band.unit, {}});
    }
    for (const auto& [k, v] : extras->metadata) out.header.metadata[k] = v;
  }
  return out;
}

}  // namespace

absl::StatusOr<RasterSet> rasterFromSnapshot(const MapSnapshot& snapshot, const Region& region,
                                             std::vector<LayerRequest> layers) {
  auto bands = snapshotBands(snapshot, region, std::move(layers));
  if (!bands.ok()) return bands.status();
  auto values = snapshot.layers(bands->layers, bands->range);
  RasterSet out = std::move(bands->header);
  for (std::size_t b = 0; b < values.size(); ++b) out.bands[b].values = std::move(values[b]);
  return out;
}

namespace {

// `layer` (column-major, row 0 south) as GDAL's row-major lines, north first.
void northUpRows(const Layer& layer, std::vector<float>& out) {
  out.resize(static_cast<std::size_t>(layer.size()));
  Eigen::Map<Eigen::Matrix<float, Eigen::Dynamic, Eigen::Dynamic, Eigen::RowMajor>>(
      out.data(), layer.rows(), layer.cols()) = layer.colwise().reverse();
}

// Writes band b's values into `north_up` (GDAL's order: rows north first).
using BandSource = std::function<absl::Status(std::size_t band, std::vector<float>& north_up)>;

BandSource rasterBands(const RasterSet& raster) {
  return [&raster](std::size_t b, std::vector<float>& north_up) {
    const auto& band = raster.bands[b];
    const auto& g = raster.geometry;
    if (band.values.rows() != g.rows || band.values.cols() != g.columns) {
      return absl::InvalidArgumentError(
          absl::StrCat("band '", band.name, "' does not match the grid size"));
    }
    northUpRows(band.values, north_up);
    return absl::OkStatus();
  };
}

// Extracts each band from the snapshot as GDAL asks for it: layers, prior, extras in turn.
BandSource snapshotSource(const MapSnapshot& snapshot, const SnapshotBands& bands) {
  return [&snapshot, &bands](std::size_t b, std::vector<float>& north_up) {
    if (b < bands.layers.size()) {
      snapshot.layerNorthUp(bands.layers[b], bands.range, north_up.data());
      return absl::OkStatus();
    }
    b -= bands.layers.size();
    const auto& range = bands.range;
    if (b < bands.prior.size()) {
      // The prior of never-observed cells: their evidence, NaN where estimates were fused.
      auto v = snapshot.layers({bands.prior[b], {LayerKind::kObservationCount}}, range,
                               MapSnapshot::Unobserved::kEvidence);
      v[0] = (v[1].array() > 0).select(std::numeric_limits<float>::quiet_NaN(), v[0]);
      northUpRows(v[0], north_up);
      return absl::OkStatus();
    }
    b -= bands.prior.size();
    const Layer& full = bands.extras->bands[b].values;
    northUpRows(Layer(full.block(range.row0, range.column0, range.rows, range.columns)), north_up);
    return absl::OkStatus();
  };
}

// Geotransform, CRS (+ WKT2 metadata), metadata and every band of `header` with its
// description, unit and NaN nodata; the values come from `values`, one band at a time.
absl::Status fillDataset(GDALDataset* ds, const RasterSet& header, const BandSource& values,
                         const std::string& path) {
  const auto& g = header.geometry;
  gdal::setGeoTransform(*ds, g);
  OGRSpatialReference srs;
  if (!header.crs_wkt.empty() && srs.importFromWkt(header.crs_wkt.c_str()) == OGRERR_NONE) {
    ds->SetSpatialRef(&srs);
    ds->SetMetadataItem("REGOLITH_CRS_WKT2", header.crs_wkt.c_str());
  }
  for (const auto& [k, v] : header.metadata) ds->SetMetadataItem(k.c_str(), v.c_str());
  std::vector<float> north_up;
  for (std::size_t b = 0; b < header.bands.size(); ++b) {
    const auto& band = header.bands[b];
    GDALRasterBand* out = ds->GetRasterBand(static_cast<int>(b) + 1);
    out->SetDescription(band.name.c_str());
    out->SetNoDataValue(std::numeric_limits<double>::quiet_NaN());
    if (!band.unit.empty()) out->SetUnitType(band.unit.c_str());
    if (!band.categories.empty()) {
      char** names = nullptr;
      for (const auto& c : band.categories) names = CSLAddString(names, c.c_str());
      out->SetCategoryNames(names);
      CSLDestroy(names);
      out->SetMetadataItem("CLASS_NAMES", absl::StrJoin(band.categories, ",").c_str());
    }
    north_up.resize(static_cast<std::size_t>(g.rows) * g.columns);
    if (auto s = values(b, north_up); !s.ok()) return s;
    if (out->RasterIO(GF_Write, 0, 0, g.columns, g.rows, north_up.data(), g.columns, g.rows,
                      GDT_Float32, 0, 0) != CE_None) {
      return absl::DataLossError(absl::StrCat(path, ": write failed: ", CPLGetLastErrorMsg()));
    }
  }
  return absl::OkStatus();
}

}  // namespace

namespace {

// Closing flushes the last tiles and the directory; a full disk shows up here, not in RasterIO
// (GDALClose itself returns nothing in GDAL 3.6).
absl::Status close(gdal::DatasetPtr ds, const std::string& path) {
  CPLErrorReset();
  ds.reset();
  if (CPLGetLastErrorType() >= CE_Failure) {
    return absl::DataLossError(
        absl::StrCat(path, ": write failed while closing: ", CPLGetLastErrorMsg()));
  }
  return absl::OkStatus();
}

absl::Status writeTiff(const std::string& path, const RasterSet& header, const BandSource& values,
                       const GeoTiffOptions& compression) {
  gdal::registerDrivers();
  GDALDriver* driver = GetGDALDriverManager()->GetDriverByName("GTiff");
  if (!driver) return absl::InternalError("GDAL has no GTiff driver");
  if (header.bands.empty()) return absl::InvalidArgumentError("no bands to write");
  if (auto s = checkGeoTiffOptions(compression); !s.ok()) return s;
  const auto& g = header.geometry;
  char** options = gdal::compressionOptions(compression, /*cog=*/false);
  options = CSLSetNameValue(options, "TILED", "YES");
  options = CSLSetNameValue(options, "BLOCKXSIZE", "256");
  options = CSLSetNameValue(options, "BLOCKYSIZE", "256");
  // Band-interleaved: each band is written once, never re-compressing pixel-interleaved tiles.
  options = CSLSetNameValue(options, "INTERLEAVE", "BAND");
  gdal::DatasetPtr ds(driver->Create(path.c_str(), g.columns, g.rows,
                                     static_cast<int>(header.bands.size()), GDT_Float32, options));
  CSLDestroy(options);
  if (!ds) return absl::PermissionDeniedError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  if (auto s = fillDataset(ds.get(), header, values, path); !s.ok()) return s;
  return close(std::move(ds), path);
}

// Overview levels as the COG driver's AUTO makes them: halve until a level fits one 256 block.
std::vector<int> overviewFactors(const GridGeometry& g) {
  std::vector<int> factors;
  for (int f = 2; (g.columns + f / 2 - 1) / (f / 2) > 256 || (g.rows + f / 2 - 1) / (f / 2) > 256;
       f *= 2) {
    factors.push_back(f);
  }
  return factors;
}

// Overviews resampled by what each band holds: the mean of float layers (NaN, unobserved,
// left out), the most frequent class of a class band. Nearest would keep an arbitrary one
// cell in four per level: a 568-cell track became 142, 33 and 8 cells.
absl::Status buildOverviews(GDALDataset& ds, const RasterSet& header, const std::string& path) {
  auto factors = overviewFactors(header.geometry);
  // GDAL's MEM driver builds overviews for all bands at once only: every band by the mean
  // first, then the class bands' levels again by the mode (a small share of the work).
  if (GDALBuildOverviews(&ds, "AVERAGE", static_cast<int>(factors.size()), factors.data(), 0,
                         nullptr, nullptr, nullptr) != CE_None) {
    return absl::InternalError(absl::StrCat(path, ": overviews: ", CPLGetLastErrorMsg()));
  }
  for (std::size_t b = 0; b < header.bands.size(); ++b) {
    if (header.bands[b].categories.empty()) continue;
    GDALRasterBand* band = ds.GetRasterBand(static_cast<int>(b) + 1);
    std::vector<GDALRasterBandH> levels;
    for (int i = 0; i < band->GetOverviewCount(); ++i) levels.push_back(band->GetOverview(i));
    if (GDALRegenerateOverviews(band, static_cast<int>(levels.size()), levels.data(), "MODE",
                                nullptr, nullptr) != CE_None) {
      return absl::InternalError(absl::StrCat(path, ": class overviews: ", CPLGetLastErrorMsg()));
    }
  }
  return absl::OkStatus();
}

absl::Status writeCog(const std::string& path, const RasterSet& header, const BandSource& values,
                      const GeoTiffOptions& compression) {
  gdal::registerDrivers();
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDriver* cog = GetGDALDriverManager()->GetDriverByName("COG");
  if (!mem || !cog) return absl::InternalError("GDAL lacks the MEM or COG driver");
  if (header.bands.empty()) return absl::InvalidArgumentError("no bands to write");
  if (auto s = checkGeoTiffOptions(compression); !s.ok()) return s;
  const auto& g = header.geometry;
  gdal::DatasetPtr staging(mem->Create("", g.columns, g.rows, static_cast<int>(header.bands.size()),
                                       GDT_Float32, nullptr));
  if (!staging) return absl::ResourceExhaustedError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  if (auto s = fillDataset(staging.get(), header, values, path); !s.ok()) return s;
  const bool overviews = !overviewFactors(g).empty();
  if (overviews) {
    if (auto s = buildOverviews(*staging, header, path); !s.ok()) return s;
  }
  char** options = gdal::compressionOptions(compression, /*cog=*/true);
  options = CSLSetNameValue(options, "BLOCKSIZE", "256");
  options = CSLSetNameValue(options, "OVERVIEWS", overviews ? "FORCE_USE_EXISTING" : "NONE");
  gdal::DatasetPtr out(
      cog->CreateCopy(path.c_str(), staging.get(), FALSE, options, nullptr, nullptr));
  CSLDestroy(options);
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  return close(std::move(out), path);
}

}  // namespace

absl::Status writeGeoTiff(const std::string& path, const RasterSet& raster,
                          const GeoTiffOptions& compression) {
  return writeTiff(path, raster, rasterBands(raster), compression);
}

absl::Status writeCloudOptimisedGeoTiff(const std::string& path, const RasterSet& raster,
                                        const GeoTiffOptions& compression) {
  return writeCog(path, raster, rasterBands(raster), compression);
}

absl::Status writeGeoTiff(const std::string& path, const MapSnapshot& snapshot,
                          const Region& region, std::vector<LayerRequest> layers,
                          const GeoTiffOptions& compression, const ExportExtras& extras) {
  auto bands = snapshotBands(snapshot, region, std::move(layers), &extras);
  if (!bands.ok()) return bands.status();
  return writeTiff(path, bands->header, snapshotSource(snapshot, *bands), compression);
}

absl::Status writeCloudOptimisedGeoTiff(const std::string& path, const MapSnapshot& snapshot,
                                        const Region& region, std::vector<LayerRequest> layers,
                                        const GeoTiffOptions& compression,
                                        const ExportExtras& extras) {
  auto bands = snapshotBands(snapshot, region, std::move(layers), &extras);
  if (!bands.ok()) return bands.status();
  return writeCog(path, bands->header, snapshotSource(snapshot, *bands), compression);
}

}  // namespace regolith::mapping
