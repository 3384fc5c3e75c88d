// Reading GeoTIFFs back: rasters, map snapshots exported by Regolith, and prior maps.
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
#include "absl/strings/str_split.h"
#include "regolith/mapping/Export.h"

namespace regolith::mapping {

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
  gdal::registerDrivers();
  gdal::DatasetPtr ds(GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
  if (!ds) return absl::NotFoundError(absl::StrCat(path, ": cannot open as a raster"));
  return metadataOf(*ds);
}

absl::StatusOr<RasterSet> readGeoTiff(const std::string& path) {
  gdal::registerDrivers();
  gdal::DatasetPtr ds(GDALDataset::Open(path.c_str(), GDAL_OF_RASTER | GDAL_OF_READONLY));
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

namespace {

// A Regolith export's metadata item; FailedPrecondition naming the file when it is missing.
absl::StatusOr<std::string> exportMetadata(const RasterSet& raster, const std::string& path,
                                           const char* key) {
  const auto it = raster.metadata.find(key);
  if (it == raster.metadata.end()) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": no ", key, " metadata; not a Regolith map export"));
  }
  return it->second;
}

// The classes (names, costs, lethal flags) the export's metadata lists.
absl::StatusOr<std::vector<TerrainClass>> exportedClasses(const RasterSet& raster,
                                                          const std::string& path) {
  auto names = exportMetadata(raster, path, "REGOLITH_CLASSES");
  auto costs = exportMetadata(raster, path, "REGOLITH_CLASS_COSTS");
  auto lethal = exportMetadata(raster, path, "REGOLITH_CLASS_LETHAL");
  for (const auto* s : {&names, &costs, &lethal}) {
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
  return classes;
}

// The bands a snapshot is rebuilt from; the optional ones null when the export lacks them.
struct SnapshotLayers {
  const Layer* count = nullptr;
  const Layer* epistemic = nullptr;
  std::vector<const Layer*> probability;  // per class
  const Layer* elevation = nullptr;
  const Layer* classifier_entropy = nullptr;
  const Layer* mutual_information = nullptr;
  const Layer* last_update = nullptr;
  const Layer* novelty = nullptr;  // absent from exports older than the layer: none
  // The prior of never-observed cells, when the export carries it (maps with a prior map).
  const Layer* prior_epistemic = nullptr;
  std::vector<const Layer*> prior_probability;
  bool has_prior = false;
};

absl::StatusOr<SnapshotLayers> snapshotLayers(const RasterSet& raster,
                                              const std::vector<TerrainClass>& classes,
                                              const std::string& path) {
  const auto band = [&](const std::string& name) -> const Layer* {
    for (const auto& b : raster.bands) {
      if (b.name == name) return &b.values;
    }
    return nullptr;
  };
  SnapshotLayers l;
  l.count = band("observation_count");
  l.epistemic = band("epistemic");
  l.elevation = band("elevation");
  for (const auto& c : classes) l.probability.push_back(band("probability/" + c.name));
  std::string missing;
  if (!l.count) missing = "observation_count";
  if (!l.epistemic) missing = "epistemic";
  for (std::size_t k = 0; k < l.probability.size(); ++k) {
    if (!l.probability[k]) missing = "probability/" + classes[k].name;
  }
  if (!missing.empty()) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": no band '", missing, "'; export every layer to plan on it"));
  }
  l.classifier_entropy = band("classifier_entropy");
  l.mutual_information = band("mutual_information");
  l.last_update = band("last_update_s");
  l.novelty = band("novelty");
  l.prior_epistemic = band("prior/epistemic");
  for (const auto& c : classes) l.prior_probability.push_back(band("prior/probability/" + c.name));
  l.has_prior =
      l.prior_epistemic && std::all_of(l.prior_probability.begin(), l.prior_probability.end(),
                                       [](const Layer* p) { return p != nullptr; });
  if (raster.metadata.count("REGOLITH_PRIOR_BANDS") && !l.has_prior) {
    return absl::FailedPreconditionError(
        absl::StrCat(path, ": REGOLITH_PRIOR_BANDS set but a prior band is missing"));
  }
  return l;
}

// Evidence back from the layers: sum(alpha) = K alpha0 / epistemic, alpha_k = p_k sum(alpha).
absl::StatusOr<std::shared_ptr<CellStore>> evidenceFrom(const SnapshotLayers& l,
                                                        const GridGeometry& g, int K, float alpha0,
                                                        const std::string& path) {
  auto cells = std::make_shared<CellStore>(K, alpha0);
  const auto finiteOr0 = [](const Layer* layer, int r, int c) {
    return layer && std::isfinite((*layer)(r, c)) ? (*layer)(r, c) : 0.f;
  };
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const float n = (*l.count)(r, c);
      if (!(n > 0)) {
        // Unobserved: the uniform prior (allocating nothing), or the exported prior.
        if (!l.has_prior || !std::isfinite((*l.prior_epistemic)(r, c))) continue;
        const float e = (*l.prior_epistemic)(r, c);
        if (!(e > 0)) {
          return absl::InvalidArgumentError(
              absl::StrCat(path, ": prior/epistemic band at row ", r, ", column ", c, " is ", e));
        }
        float* cell = cells->mutableCell({r, c});
        const float sum = static_cast<float>(K) * alpha0 / e;
        for (int k = 0; k < K; ++k)
          cell[(CellStore::kAlpha + k) * CellStore::kStride] =
              (*l.prior_probability[k])(r, c) * sum;
        continue;
      }
      const float e = (*l.epistemic)(r, c);
      if (!(e > 0 && e <= 1)) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": epistemic band at row ", r, ", column ", c, " is ", e));
      }
      const float sum = static_cast<float>(K) * alpha0 / e;
      float* cell = cells->mutableCell({r, c});
      const auto at = [&](int plane) -> float& { return cell[plane * CellStore::kStride]; };
      at(CellStore::kCount) = n;
      at(CellStore::kWeight) = 1;  // the export keeps means, not sums: weight 1 carries them
      at(CellStore::kElevationSum) = finiteOr0(l.elevation, r, c);
      at(CellStore::kEntropySum) = finiteOr0(l.classifier_entropy, r, c) * n;
      at(CellStore::kMutualInfoSum) = finiteOr0(l.mutual_information, r, c) * n;
      at(CellStore::kLastUpdate) = finiteOr0(l.last_update, r, c);
      at(CellStore::kNovelWeight) = finiteOr0(l.novelty, r, c);  // a share of weight 1
      for (int k = 0; k < K; ++k) at(CellStore::kAlpha + k) = (*l.probability[k])(r, c) * sum;
    }
  }
  return cells;
}

}  // namespace

absl::StatusOr<std::shared_ptr<const MapSnapshot>> readSnapshotGeoTiff(const std::string& path) {
  auto raster = readGeoTiff(path);
  if (!raster.ok()) return raster.status();
  auto classes = exportedClasses(*raster, path);
  if (!classes.ok()) return classes.status();
  auto prior = exportMetadata(*raster, path, "REGOLITH_PRIOR_ALPHA");
  if (!prior.ok()) return prior.status();
  const float alpha0 = static_cast<float>(std::atof(prior->c_str()));
  auto layers = snapshotLayers(*raster, *classes, path);
  if (!layers.ok()) return layers.status();
  const int K = static_cast<int>(classes->size());
  auto cells = evidenceFrom(*layers, raster->geometry, K, alpha0, path);
  if (!cells.ok()) return cells.status();
  const auto optional = [&](const char* key, const char* fallback) {
    return exportMetadata(*raster, path, key).value_or(fallback);
  };
  const double epoch = std::atof(optional("REGOLITH_TIME_EPOCH_S", "0").c_str());
  auto frame = GeoFrame::fromCrs(optional("REGOLITH_FRAME", "snapshot"), raster->crs_wkt);
  if (!frame.ok()) return frame.status();
  const auto version = std::strtoull(optional("REGOLITH_MAP_VERSION", "0").c_str(), nullptr, 10);
  return std::make_shared<const MapSnapshot>(
      raster->geometry, std::make_shared<const GeoFrame>(std::move(*frame)),
      ClassCatalogue(std::move(*classes)), version, std::move(*cells), epoch);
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

}  // namespace regolith::mapping
