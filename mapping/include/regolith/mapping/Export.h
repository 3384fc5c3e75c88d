#pragma once
// File exports of map snapshots (GDAL, OctoMap) and raster import.

#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::mapping {

struct NamedBand {
  std::string name;  // band description, e.g. "cost"
  std::string unit;  // e.g. "nats", "m"; empty for unitless
  Layer values;      // [rows, columns], row 0 south
  // A class band: the name of each class index. Written as the band's GDAL category names
  // (and CLASS_NAMES metadata, which stays inside the file); its COG overviews take the most
  // frequent class (mode), float bands the mean.
  std::vector<std::string> categories = {};
};

struct RasterSet {
  GridGeometry geometry;
  std::string crs_wkt;
  std::vector<NamedBand> bands;
  std::map<std::string, std::string> metadata;
};

// Bands a caller adds to a snapshot export (the planner's cost per metre, say), over the
// snapshot's whole grid (row 0 south): the writers crop them to the exported region. Their
// metadata items join the file's.
struct ExportExtras {
  std::vector<NamedBand> bands;
  std::map<std::string, std::string> metadata;
};

// The requested layers of a snapshot over a region (all layers when `layers` is empty).
absl::StatusOr<RasterSet> rasterFromSnapshot(const MapSnapshot& snapshot, const Region& region,
                                             std::vector<LayerRequest> layers);
// Every layer: cost, entropy, epistemic, count, argmax, elevation, classifier entropy, mutual
// information, last update, risk-adjusted cost, then one probability per class.
std::vector<LayerRequest> allLayers(int classes);

// Lossless tile compression of GeoTIFF exports. DEFLATE opens everywhere (the default); ZSTD
// is several times faster on float maps at about the same size (GDAL >= 2.3, QGIS, rasterio);
// LZW for old readers; none for the fastest write.
enum class TiffCompression { kDeflate, kZstd, kLzw, kNone };
struct GeoTiffOptions {
  TiffCompression compression = TiffCompression::kDeflate;
  // DEFLATE 1-12, ZSTD 1-22; 0 = the codec's fastest level (1), as site maps are large.
  int level = 0;
};
// "deflate", "zstd", "lzw" or "none"; InvalidArgument naming the choices otherwise.
absl::StatusOr<TiffCompression> parseTiffCompression(const std::string& name);
std::string tiffCompressionName(TiffCompression compression);  // GDAL's name, e.g. "DEFLATE"
// InvalidArgument for a level outside the codec's range (the writers check it too).
absl::Status checkGeoTiffOptions(const GeoTiffOptions& options);

// Float32 GeoTIFF, north-up, one band per layer with its description, NaN nodata, the CRS,
// 256-px tiles, compressed on every core, metadata as GDAL metadata items. InvalidArgument for
// a level outside the codec's range.
absl::Status writeGeoTiff(const std::string& path, const RasterSet& raster,
                          const GeoTiffOptions& options = {});
// Cloud-Optimised GeoTIFF (GDAL's COG driver): the same bands and metadata, 256-px tiles,
// internal overviews (nearest neighbour), readable by HTTP range requests.
absl::Status writeCloudOptimisedGeoTiff(const std::string& path, const RasterSet& raster,
                                        const GeoTiffOptions& options = {});
// The same files straight from a snapshot (all layers when `layers` is empty), extracting one
// band at a time: memory is one band, not the whole raster. A full export (every layer) of a
// map with a prior (MapSnapshot::hasPriorEvidence) also carries the prior of its never-observed
// cells — bands "prior/epistemic" and "prior/probability/<class>", NaN on observed cells,
// metadata REGOLITH_PRIOR_BANDS=1 — so readSnapshotGeoTiff plans exactly as the server does.
// Errors as rasterFromSnapshot and the writers above; InvalidArgument for an extra band that
// does not match the snapshot's grid.
absl::Status writeGeoTiff(const std::string& path, const MapSnapshot& snapshot,
                          const Region& region, std::vector<LayerRequest> layers,
                          const GeoTiffOptions& options = {}, const ExportExtras& extras = {});
absl::Status writeCloudOptimisedGeoTiff(const std::string& path, const MapSnapshot& snapshot,
                                        const Region& region, std::vector<LayerRequest> layers,
                                        const GeoTiffOptions& options = {},
                                        const ExportExtras& extras = {});
// A GeoTIFF's dataset metadata items, without reading its bands.
absl::StatusOr<std::map<std::string, std::string>> readGeoTiffMetadata(const std::string& path);
// All bands of a GeoTIFF back into a RasterSet (rows flipped to south-first).
absl::StatusOr<RasterSet> readGeoTiff(const std::string& path);

// A snapshot rebuilt from a full GeoTIFF export (every layer), for planning offline on a saved
// map: observed cells from their layers, never-observed ones from the prior bands when the
// file has them. FailedPrecondition when the file lacks Regolith's metadata or a needed band.
absl::StatusOr<std::shared_ptr<const MapSnapshot>> readSnapshotGeoTiff(const std::string& path);

enum class PreviewKind { kClass, kCost, kEntropy };
// RGBA PNG preview, north-up, never-observed cells transparent, with a legend strip under the
// map (class swatches in class order, or a colour ramp from 0 to the catalogue's highest cost /
// log K nats); the legend's labels go into the PNG's text metadata (REGOLITH_LEGEND) and a
// `<path>.legend.json` sidecar. The georeferencing stays in the GeoTIFF.
absl::Status writePreviewPng(const std::string& path, const MapSnapshot& snapshot,
                             const Region& region, PreviewKind kind);
// Imports a prior map GeoTIFF into `map` (before any estimate): bands "probability/<class>"
// for every class of the map's catalogue, or one "cost" band mapped onto the two classes whose
// costs bracket it (linear between them, the extreme class beyond). The raster must be in the
// map's CRS (compared with OGR IsSame); each map cell takes the raster cell under its centre;
// cells outside the raster or NaN keep the uniform prior.
absl::StatusOr<std::uint64_t> importPriorGeoTiff(TerrainMap& map, const std::string& path,
                                                 float weight);

// ColorOcTree (stock OctoMap: octovis, octomap-tools) of the observed cells at the rover's mean
// altitude, coloured by argmax class (or by expected cost on the preview's colour ramp). For
// the class evidence itself see TerrainOctree.h.
enum class OctreeColouring { kClass, kCost };
absl::Status writeOctomap(const std::string& path, const MapSnapshot& snapshot,
                          const Region& region,
                          OctreeColouring colouring = OctreeColouring::kClass);

// RGB colour of class k (a fixed palette; rock grey, sand ochre first).
std::array<std::uint8_t, 3> classColour(int k);

}  // namespace regolith::mapping
