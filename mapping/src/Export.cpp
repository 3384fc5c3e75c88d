#include "regolith/mapping/Export.h"

#include <cpl_string.h>
#include <gdal_priv.h>
#include <octomap/ColorOcTree.h>
#include <ogr_spatialref.h>

#include <algorithm>
#include <array>
#include <cmath>
#include <fstream>
#include <functional>
#include <memory>
#include <mutex>
#include <nlohmann/json.hpp>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/strings/str_split.h"

namespace regolith::mapping {
namespace {

void registerGdal() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

struct DatasetCloser {
  void operator()(GDALDataset* d) const { GDALClose(d); }
};
using DatasetPtr = std::unique_ptr<GDALDataset, DatasetCloser>;

// North-up: GDAL's first row is the northern edge.
void setGeoTransform(GDALDataset& ds, const GridGeometry& g) {
  double transform[6] = {
      g.origin_m.x(), g.resolution_m, 0, g.origin_m.y() + g.rows * g.resolution_m, 0,
      -g.resolution_m};
  ds.SetGeoTransform(transform);
}

}  // namespace

std::array<std::uint8_t, 3> classColour(int k) {
  static constexpr std::array<std::array<std::uint8_t, 3>, 8> palette = {{{128, 128, 128},
                                                                          {214, 170, 90},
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
    for (int k = 0; k < snapshot.classes(); ++k) out.prior.push_back({LayerKind::kClassProbability, k});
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
  setGeoTransform(*ds, g);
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
    north_up.resize(static_cast<std::size_t>(g.rows) * g.columns);
    if (auto s = values(b, north_up); !s.ok()) return s;
    if (out->RasterIO(GF_Write, 0, 0, g.columns, g.rows, north_up.data(), g.columns, g.rows,
                      GDT_Float32, 0, 0) != CE_None) {
      return absl::DataLossError(absl::StrCat(path, ": write failed: ", CPLGetLastErrorMsg()));
    }
  }
  return absl::OkStatus();
}

int maxLevel(TiffCompression compression) {
  return compression == TiffCompression::kDeflate ? 12
         : compression == TiffCompression::kZstd  ? 22
                                                  : 0;
}

// GDAL creation options for the codec and its level (the GTiff driver names the level ZLEVEL or
// ZSTD_LEVEL, the COG driver LEVEL).
char** compressionOptions(const GeoTiffOptions& options, bool cog) {
  char** out = nullptr;
  out = CSLSetNameValue(out, "COMPRESS", tiffCompressionName(options.compression).c_str());
  if (maxLevel(options.compression) > 0) {
    const std::string level = std::to_string(options.level == 0 ? 1 : options.level);
    const char* key = cog                                                ? "LEVEL"
                      : options.compression == TiffCompression::kDeflate ? "ZLEVEL"
                                                                         : "ZSTD_LEVEL";
    out = CSLSetNameValue(out, key, level.c_str());
  }
  out = CSLSetNameValue(out, "NUM_THREADS", "ALL_CPUS");  // tiles compress in parallel
  return out;
}

}  // namespace

absl::StatusOr<TiffCompression> parseTiffCompression(const std::string& name) {
  if (name == "deflate") return TiffCompression::kDeflate;
  if (name == "zstd") return TiffCompression::kZstd;
  if (name == "lzw") return TiffCompression::kLzw;
  if (name == "none") return TiffCompression::kNone;
  return absl::InvalidArgumentError(
      absl::StrCat("compression '", name, "' is not one of deflate, zstd, lzw, none"));
}

std::string tiffCompressionName(TiffCompression compression) {
  switch (compression) {
    case TiffCompression::kDeflate:
      return "DEFLATE";
    case TiffCompression::kZstd:
      return "ZSTD";
    case TiffCompression::kLzw:
      return "LZW";
    case TiffCompression::kNone:
      return "NONE";
  }
  return "NONE";
}

absl::Status checkGeoTiffOptions(const GeoTiffOptions& options) {
  const int max_level = maxLevel(options.compression);
  if (options.level == 0 || (max_level > 0 && options.level >= 1 && options.level <= max_level)) {
    return absl::OkStatus();
  }
  const std::string codec = tiffCompressionName(options.compression);
  return absl::InvalidArgumentError(
      max_level == 0
          ? absl::StrCat("compression level ", options.level, ": ", codec, " has no levels")
          : absl::StrCat("compression level ", options.level, ": ", codec, " takes 1-", max_level));
}

namespace {

// Closing flushes the last tiles and the directory; a full disk shows up here, not in RasterIO
// (GDALClose itself returns nothing in GDAL 3.6).
absl::Status close(DatasetPtr ds, const std::string& path) {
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
  registerGdal();
  GDALDriver* driver = GetGDALDriverManager()->GetDriverByName("GTiff");
  if (!driver) return absl::InternalError("GDAL has no GTiff driver");
  if (header.bands.empty()) return absl::InvalidArgumentError("no bands to write");
  if (auto s = checkGeoTiffOptions(compression); !s.ok()) return s;
  const auto& g = header.geometry;
  char** options = compressionOptions(compression, /*cog=*/false);
  options = CSLSetNameValue(options, "TILED", "YES");
  options = CSLSetNameValue(options, "BLOCKXSIZE", "256");
  options = CSLSetNameValue(options, "BLOCKYSIZE", "256");
  // Band-interleaved: each band is written once, never re-compressing pixel-interleaved tiles.
  options = CSLSetNameValue(options, "INTERLEAVE", "BAND");
  DatasetPtr ds(driver->Create(path.c_str(), g.columns, g.rows,
                               static_cast<int>(header.bands.size()), GDT_Float32, options));
  CSLDestroy(options);
  if (!ds) return absl::PermissionDeniedError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  if (auto s = fillDataset(ds.get(), header, values, path); !s.ok()) return s;
  return close(std::move(ds), path);
}

absl::Status writeCog(const std::string& path, const RasterSet& header, const BandSource& values,
                      const GeoTiffOptions& compression) {
  registerGdal();
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDriver* cog = GetGDALDriverManager()->GetDriverByName("COG");
  if (!mem || !cog) return absl::InternalError("GDAL lacks the MEM or COG driver");
  if (header.bands.empty()) return absl::InvalidArgumentError("no bands to write");
  if (auto s = checkGeoTiffOptions(compression); !s.ok()) return s;
  const auto& g = header.geometry;
  DatasetPtr staging(mem->Create("", g.columns, g.rows, static_cast<int>(header.bands.size()),
                                 GDT_Float32, nullptr));
  if (!staging) return absl::ResourceExhaustedError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  if (auto s = fillDataset(staging.get(), header, values, path); !s.ok()) return s;
  char** options = compressionOptions(compression, /*cog=*/true);
  options = CSLSetNameValue(options, "BLOCKSIZE", "256");
  options = CSLSetNameValue(options, "OVERVIEWS", "AUTO");
  options = CSLSetNameValue(options, "RESAMPLING", "NEAREST");  // class indices stay classes
  DatasetPtr out(cog->CreateCopy(path.c_str(), staging.get(), FALSE, options, nullptr, nullptr));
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

namespace {

// The dataset's default-domain metadata items (KEY=VALUE).
std::map<std::string, std::string> metadataOf(GDALDataset& ds) {
  std::map<std::string, std::string> out;
  if (char** md = ds.GetMetadata()) {
    for (int i = 0; md[i]; ++i) {
      const std::string item = md[i];
      const auto eq = item.find('=');
      if (eq != std::string::npos) out[item.substr(0, eq)] = item.substr(eq + 1);
    }
  }
  return out;
}

}  // namespace

absl::StatusOr<std::map<std::string, std::string>> readGeoTiffMetadata(const std::string& path) {
  registerGdal();
  DatasetPtr ds(GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  if (!ds) return absl::NotFoundError(absl::StrCat(path, ": cannot open as a raster"));
  return metadataOf(*ds);
}

absl::StatusOr<RasterSet> readGeoTiff(const std::string& path) {
  registerGdal();
  DatasetPtr ds(GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  if (!ds) return absl::NotFoundError(absl::StrCat(path, ": cannot open as a raster"));
  double t[6];
  if (ds->GetGeoTransform(t) != CE_None || t[2] != 0 || t[4] != 0 || t[5] >= 0 ||
      std::abs(t[1] + t[5]) > 1e-9) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": needs a north-up geotransform with square cells"));
  }
  RasterSet out;
  auto& g = out.geometry;
  g.columns = ds->GetRasterXSize();
  g.rows = ds->GetRasterYSize();
  g.resolution_m = t[1];
  g.origin_m = Position(t[0], t[3] + t[5] * g.rows);
  if (const OGRSpatialReference* srs = ds->GetSpatialRef()) {
    char* wkt = nullptr;
    const char* opts[] = {"FORMAT=WKT2_2019", nullptr};
    srs->exportToWkt(&wkt, opts);
    out.crs_wkt = wkt ? wkt : "";
    CPLFree(wkt);
  }
  out.metadata = metadataOf(*ds);
  std::vector<float> row(static_cast<std::size_t>(g.columns));
  for (int b = 1; b <= ds->GetRasterCount(); ++b) {
    GDALRasterBand* band = ds->GetRasterBand(b);
    NamedBand nb;
    nb.name = band->GetDescription();
    nb.unit = band->GetUnitType();
    nb.values.resize(g.rows, g.columns);
    for (int r = 0; r < g.rows; ++r) {
      if (band->RasterIO(GF_Read, 0, r, g.columns, 1, row.data(), g.columns, 1, GDT_Float32, 0,
                         0) != CE_None) {
        return absl::DataLossError(
            absl::StrCat(path, ": band ", b, " row ", r, ": ", CPLGetLastErrorMsg()));
      }
      for (int c = 0; c < g.columns; ++c) nb.values(g.rows - 1 - r, c) = row[c];
    }
    out.bands.push_back(std::move(nb));
  }
  return out;
}

absl::StatusOr<std::shared_ptr<const MapSnapshot>> readSnapshotGeoTiff(const std::string& path) {
  auto raster = readGeoTiff(path);
  if (!raster.ok()) return raster.status();
  const auto meta = [&](const char* key) -> absl::StatusOr<std::string> {
    const auto it = raster->metadata.find(key);
    if (it == raster->metadata.end()) {
      return absl::FailedPreconditionError(
          absl::StrCat(path, ": no ", key, " metadata; not a Regolith map export"));
    }
    return it->second;
  };
  auto names = meta("REGOLITH_CLASSES");
  auto costs = meta("REGOLITH_CLASS_COSTS");
  auto lethal = meta("REGOLITH_CLASS_LETHAL");
  auto prior = meta("REGOLITH_PRIOR_ALPHA");
  for (const auto* s : {&names, &costs, &lethal, &prior}) {
    if (!s->ok()) return s->status();
  }
  const std::vector<std::string> class_names = absl::StrSplit(*names, ',');
  const std::vector<std::string> class_costs = absl::StrSplit(*costs, ',');
  const std::vector<std::string> class_lethal = absl::StrSplit(*lethal, ',');
  if (class_costs.size() != class_names.size() || class_lethal.size() != class_names.size()) {
    return absl::InvalidArgumentError(
        absl::StrCat(path, ": class metadata lists differ in length"));
  }
  std::vector<TerrainClass> classes;
  for (std::size_t k = 0; k < class_names.size(); ++k) {
    classes.push_back({class_names[k], std::atof(class_costs[k].c_str()), class_lethal[k] == "1"});
  }
  const float alpha0 = static_cast<float>(std::atof(prior->c_str()));
  const auto band = [&](const std::string& name) -> const Layer* {
    for (const auto& b : raster->bands) {
      if (b.name == name) return &b.values;
    }
    return nullptr;
  };
  const Layer* count = band("observation_count");
  const Layer* epistemic = band("epistemic");
  const Layer* elevation = band("elevation");
  std::vector<const Layer*> probability;
  for (const auto& n : class_names) probability.push_back(band("probability/" + n));
  std::string missing;
  if (!count) missing = "observation_count";
  if (!epistemic) missing = "epistemic";
  for (std::size_t k = 0; k < probability.size(); ++k) {
    if (!probability[k]) missing = "probability/" + class_names[k];
  }
  if (!missing.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": no band '", missing, "'; export every layer to plan on it"));
  }
  // Evidence back from the layers: sum(alpha) = K alpha0 / epistemic, alpha_k = p_k sum(alpha).
  const auto& g = raster->geometry;
  const int K = static_cast<int>(classes.size());
  auto cells = std::make_shared<CellStore>(K, alpha0);
  const Layer* classifier_entropy = band("classifier_entropy");
  const Layer* mutual_information = band("mutual_information");
  const Layer* last_update = band("last_update_s");
  const Layer* novelty = band("novelty");  // absent from exports older than the layer: none
  const auto finiteOr0 = [](const Layer* l, int r, int c) {
    return l && std::isfinite((*l)(r, c)) ? (*l)(r, c) : 0.f;
  };
  // The prior of never-observed cells, when the export carries it (maps with a prior map).
  const Layer* prior_epistemic = band("prior/epistemic");
  std::vector<const Layer*> prior_probability;
  for (const auto& n : class_names) prior_probability.push_back(band("prior/probability/" + n));
  const bool has_prior =
      prior_epistemic && std::all_of(prior_probability.begin(), prior_probability.end(),
                                     [](const Layer* l) { return l != nullptr; });
  if (raster->metadata.count("REGOLITH_PRIOR_BANDS") && !has_prior) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": REGOLITH_PRIOR_BANDS set but a prior band is missing"));
  }
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const float n = (*count)(r, c);
      if (!(n > 0)) {
        // Unobserved: the uniform prior (allocating nothing), or the exported prior.
        if (!has_prior || !std::isfinite((*prior_epistemic)(r, c))) continue;
        const float e = (*prior_epistemic)(r, c);
        if (!(e > 0)) {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": prior/epistemic band at row ", r, ", column ", c, " is ", e));
        }
        float* cell = cells->mutableCell({r, c});
        const float sum = static_cast<float>(K) * alpha0 / e;
        for (int k = 0; k < K; ++k)
          cell[(CellStore::kAlpha + k) * CellStore::kStride] = (*prior_probability[k])(r, c) * sum;
        continue;
      }
      const float e = (*epistemic)(r, c);
      if (!(e > 0 && e <= 1)) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": epistemic band at row ", r, ", column ", c, " is ", e));
      }
      const float sum = static_cast<float>(K) * alpha0 / e;
      float* cell = cells->mutableCell({r, c});
      const auto at = [&](int plane) -> float& { return cell[plane * CellStore::kStride]; };
      at(CellStore::kCount) = n;
      at(CellStore::kWeight) = 1;  // the export keeps means, not sums: weight 1 carries them
      at(CellStore::kElevationSum) = finiteOr0(elevation, r, c);
      at(CellStore::kEntropySum) = finiteOr0(classifier_entropy, r, c) * n;
      at(CellStore::kMutualInfoSum) = finiteOr0(mutual_information, r, c) * n;
      at(CellStore::kLastUpdate) = finiteOr0(last_update, r, c);
      at(CellStore::kNovelWeight) = finiteOr0(novelty, r, c);  // a share of weight 1
      for (int k = 0; k < K; ++k) at(CellStore::kAlpha + k) = (*probability[k])(r, c) * sum;
    }
  }
  const double epoch = std::atof(meta("REGOLITH_TIME_EPOCH_S").value_or("0").c_str());
  auto frame = GeoFrame::fromCrs(meta("REGOLITH_FRAME").value_or("snapshot"), raster->crs_wkt);
  if (!frame.ok()) return frame.status();
  const auto version =
      std::strtoull(meta("REGOLITH_MAP_VERSION").value_or("0").c_str(), nullptr, 10);
  return std::make_shared<const MapSnapshot>(g, std::make_shared<const GeoFrame>(std::move(*frame)),
                                             ClassCatalogue(std::move(classes)), version,
                                             std::move(cells), epoch);
}

namespace {

constexpr int kLegendGap = 4, kLegendHeight = 20;

// A perceptually ordered ramp (dark blue -> teal -> green -> yellow), t in [0, 1].
std::array<std::uint8_t, 3> ramp(float t) {
  static constexpr std::array<std::array<float, 3>, 5> stops = {
      {{68, 1, 84}, {59, 82, 139}, {33, 145, 140}, {94, 201, 98}, {253, 231, 37}}};
  t = std::clamp(t, 0.f, 1.f) * 4;
  const int i = std::min(3, static_cast<int>(t));
  const float f = t - i;
  std::array<std::uint8_t, 3> out{};
  for (int ch = 0; ch < 3; ++ch) {
    out[ch] = static_cast<std::uint8_t>(stops[i][ch] + f * (stops[i + 1][ch] - stops[i][ch]));
  }
  return out;
}

}  // namespace

absl::Status writePreviewPng(const std::string& path, const MapSnapshot& snapshot,
                             const Region& region, PreviewKind kind) {
  registerGdal();
  auto range = cellsIn(snapshot.geometry(), region);
  if (!range.ok()) return range.status();
  GDALDriver* mem = GetGDALDriverManager()->GetDriverByName("MEM");
  GDALDriver* png = GetGDALDriverManager()->GetDriverByName("PNG");
  if (!mem || !png) return absl::InternalError("GDAL lacks the MEM or PNG driver");
  const int K = snapshot.classes();
  const float max_entropy = std::log(static_cast<float>(K));
  float max_cost = 0;
  for (const auto& c : snapshot.catalogue().classes())
    max_cost = std::max(max_cost, static_cast<float>(c.cost));
  const float lo = 0, hi = kind == PreviewKind::kEntropy ? max_entropy : std::max(max_cost, 1e-6f);
  const int width = range->columns, map_rows = range->rows;
  const int height = map_rows + kLegendGap + kLegendHeight;
  std::vector<std::uint8_t> rgba(static_cast<std::size_t>(width) * height * 4, 0);
  const auto put = [&](int r, int c, std::array<std::uint8_t, 3> rgb, std::uint8_t a = 255) {
    const std::size_t o = (static_cast<std::size_t>(r) * width + c) * 4;
    rgba[o] = rgb[0], rgba[o + 1] = rgb[1], rgba[o + 2] = rgb[2], rgba[o + 3] = a;
  };
  for (int r = 0; r < map_rows; ++r) {
    for (int c = 0; c < width; ++c) {
      const Index i{range->row0 + map_rows - 1 - r, range->column0 + c};  // north-up
      if (!snapshot.observed(i)) continue;                                // transparent
      if (kind == PreviewKind::kClass) {
        const auto colour = classColour(snapshot.argmax(i));
        // Fade towards white with the cell's entropy so uncertain cells read as pale.
        const float certainty = 1.f - snapshot.entropy(i) / max_entropy;
        std::array<std::uint8_t, 3> rgb{};
        for (int ch = 0; ch < 3; ++ch) {
          rgb[ch] = static_cast<std::uint8_t>(255 - certainty * (255 - colour[ch]));
        }
        put(r, c, rgb);
      } else {
        const float v = kind == PreviewKind::kCost ? snapshot.expectedCost(i) : snapshot.entropy(i);
        put(r, c, ramp((v - lo) / (hi - lo)));
      }
    }
  }
  // Legend strip under the map: one swatch per class, or the colour ramp from lo to hi.
  nlohmann::json legend = {{"image_rows_map", map_rows},
                           {"legend_rows", {map_rows + kLegendGap, height}}};
  for (int r = map_rows + kLegendGap; r < height; ++r) {
    for (int c = 0; c < width; ++c) {
      if (kind == PreviewKind::kClass) {
        put(r, c, classColour(std::min(K - 1, c * K / std::max(1, width))));
      } else {
        put(r, c, ramp(static_cast<float>(c) / std::max(1, width - 1)));
      }
    }
  }
  std::string text;
  if (kind == PreviewKind::kClass) {
    legend["kind"] = "class";
    legend["note"] = "swatches left to right; colours fade to white with the cell's entropy";
    for (int k = 0; k < K; ++k) {
      const auto rgb = classColour(k);
      legend["classes"].push_back(
          {{"name", snapshot.catalogue().classes()[k].name}, {"rgb", {rgb[0], rgb[1], rgb[2]}}});
      absl::StrAppend(&text, k ? ", " : "", snapshot.catalogue().classes()[k].name,
                      absl::StrFormat(" #%02x%02x%02x", rgb[0], rgb[1], rgb[2]));
    }
  } else {
    legend["kind"] = kind == PreviewKind::kCost ? "cost" : "entropy";
    legend["ramp"] = {{"min", lo},
                      {"max", hi},
                      {"unit", kind == PreviewKind::kCost ? "" : "nats"},
                      {"left_to_right", "dark blue (min) to yellow (max)"}};
    text = absl::StrFormat("%s from %.3g (left, dark blue) to %.3g (right, yellow)%s",
                           kind == PreviewKind::kCost ? "expected cost" : "entropy", lo, hi,
                           kind == PreviewKind::kEntropy ? " nats" : "");
  }
  DatasetPtr ds(mem->Create("", width, height, 4, GDT_Byte, nullptr));
  if (ds->RasterIO(GF_Write, 0, 0, width, height, rgba.data(), width, height, GDT_Byte, 4, nullptr,
                   4, static_cast<GSpacing>(width) * 4, 1) != CE_None) {
    return absl::InternalError(CPLGetLastErrorMsg());
  }
  ds->SetMetadataItem("REGOLITH_LEGEND", text.c_str());
  char** options = CSLSetNameValue(nullptr, "WRITE_METADATA_AS_TEXT", "YES");
  DatasetPtr out(png->CreateCopy(path.c_str(), ds.get(), FALSE, options, nullptr, nullptr));
  CSLDestroy(options);
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": ", CPLGetLastErrorMsg()));
  std::ofstream(path + ".legend.json") << legend.dump(2) << "\n";
  return absl::OkStatus();
}

absl::StatusOr<std::uint64_t> importPriorGeoTiff(TerrainMap& map, const std::string& path,
                                                 float weight) {
  auto raster = readGeoTiff(path);
  if (!raster.ok()) return raster.status();
  OGRSpatialReference theirs, ours;
  if (raster->crs_wkt.empty() || theirs.importFromWkt(raster->crs_wkt.c_str()) != OGRERR_NONE ||
      ours.importFromWkt(map.frame().wkt().c_str()) != OGRERR_NONE || !theirs.IsSame(&ours)) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": the prior map's CRS is not the map frame's (", map.frame().name(),
                     "); reproject it first (gdalwarp -t_srs)"));
  }
  const auto& classes = map.catalogue().classes();
  const int K = static_cast<int>(classes.size());
  const auto band = [&](const std::string& name) -> const Layer* {
    for (const auto& b : raster->bands) {
      if (b.name == name) return &b.values;
    }
    return nullptr;
  };
  std::vector<const Layer*> probability;
  for (const auto& c : classes) probability.push_back(band("probability/" + c.name));
  const Layer* cost = band("cost");
  const bool by_probability =
      std::all_of(probability.begin(), probability.end(), [](const Layer* l) { return l; });
  if (!by_probability && !cost) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ": a prior map needs a band 'probability/<class>' for every class or a 'cost' band"));
  }
  std::vector<int> by_cost(static_cast<std::size_t>(K));
  for (int k = 0; k < K; ++k) by_cost[k] = k;
  std::sort(by_cost.begin(), by_cost.end(),
            [&](int a, int b) { return classes[a].cost < classes[b].cost; });
  const auto& g = map.geometry();
  std::vector<Layer> prior(
      static_cast<std::size_t>(K),
      Layer::Constant(g.rows, g.columns, std::numeric_limits<float>::quiet_NaN()));
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const auto at = raster->geometry.indexOf(g.centreOf({r, c}));
      if (!at) continue;
      if (by_probability) {
        if (std::isnan((*probability[0])(at->row, at->column))) continue;
        for (int k = 0; k < K; ++k) prior[k](r, c) = (*probability[k])(at->row, at->column);
        continue;
      }
      const float v = (*cost)(at->row, at->column);
      if (std::isnan(v)) continue;
      for (int k = 0; k < K; ++k) prior[k](r, c) = 0;
      int hi = 0;
      while (hi < K && classes[by_cost[hi]].cost < v) ++hi;
      if (hi == 0 || hi == K) {
        prior[by_cost[hi == 0 ? 0 : K - 1]](r, c) = 1;
      } else {
        const double c0 = classes[by_cost[hi - 1]].cost, c1 = classes[by_cost[hi]].cost;
        const float t = static_cast<float>((v - c0) / (c1 - c0));
        prior[by_cost[hi - 1]](r, c) = 1 - t;
        prior[by_cost[hi]](r, c) = t;
      }
    }
  }
  auto cells = map.setPrior(prior, weight);
  if (!cells.ok())
    return absl::Status(cells.status().code(), absl::StrCat(path, ": ", cells.status().message()));
  return cells;
}

absl::Status writeOctomap(const std::string& path, const MapSnapshot& snapshot,
                          const Region& region, OctreeColouring colouring) {
  float max_cost = 1e-6f;
  for (const auto& c : snapshot.catalogue().classes())
    max_cost = std::max(max_cost, static_cast<float>(c.cost));
  auto range = cellsIn(snapshot.geometry(), region);
  if (!range.ok()) return range.status();
  octomap::ColorOcTree tree(snapshot.geometry().resolution_m);
  const CellRange& cr = *range;
  const Layer elevation = snapshot.layer({LayerKind::kElevation}, cr);
  for (int r = 0; r < cr.rows; ++r) {
    for (int c = 0; c < cr.columns; ++c) {
      const Index i{cr.row0 + r, cr.column0 + c};
      if (!snapshot.observed(i)) continue;
      const Position p = snapshot.geometry().centreOf(i);
      const octomap::point3d point(static_cast<float>(p.x()), static_cast<float>(p.y()),
                                   elevation(r, c));
      tree.updateNode(point, true);
      const auto colour = colouring == OctreeColouring::kClass
                              ? classColour(snapshot.argmax(i))
                              : ramp(snapshot.expectedCost(i) / max_cost);
      tree.setNodeColor(point.x(), point.y(), point.z(), colour[0], colour[1], colour[2]);
    }
  }
  // ColorOcTree::updateInnerOccupancy dereferences the root: an empty tree must not get there.
  if (tree.size() == 0) return noObservedCells(region);
  tree.updateInnerOccupancy();
  if (!tree.write(path))
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write octree"));
  return absl::OkStatus();
}

}  // namespace regolith::mapping
