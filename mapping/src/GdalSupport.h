#pragma once
// What the GDAL-backed exports and imports share (mapping-internal).

#include <gdal_priv.h>

#include <algorithm>
#include <array>
#include <cstdint>
#include <memory>
#include <mutex>

#include "regolith/mapping/Export.h"
#include "regolith/mapping/Grid.h"

namespace regolith::mapping::gdal {

inline void registerDrivers() {
  static std::once_flag once;
  std::call_once(once, [] { GDALAllRegister(); });
}

struct DatasetCloser {
  void operator()(GDALDataset* d) const { GDALClose(d); }
};
using DatasetPtr = std::unique_ptr<GDALDataset, DatasetCloser>;

// North-up: GDAL's first row is the northern edge.
inline void setGeoTransform(GDALDataset& ds, const GridGeometry& g) {
  double transform[6] = {
      g.origin_m.x(), g.resolution_m, 0, g.origin_m.y() + g.rows * g.resolution_m, 0,
      -g.resolution_m};
  ds.SetGeoTransform(transform);
}

// GDAL creation options for a GeoTIFF codec and level (checked with checkGeoTiffOptions); the
// caller owns the list (CSLDestroy).
char** compressionOptions(const GeoTiffOptions& options, bool cog);

}  // namespace regolith::mapping::gdal

namespace regolith::mapping {

// A perceptually ordered ramp (dark blue -> teal -> green -> yellow), t in [0, 1]: the PNG
// previews' and the cost octree's colours.
inline std::array<std::uint8_t, 3> ramp(float t) {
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

}  // namespace regolith::mapping
