// Map import: the input as a file GDAL opens (a GeoTIFF, or anything claiming to be one),
// imported as a prior map and read back as a saved snapshot.
#include <cstdint>
#include <string>

#include "cpl_vsi.h"
#include "gdal.h"
#include "regolith/mapping/Export.h"
#include "regolith/mapping/GeoFrame.h"
#include "regolith/mapping/TerrainMap.h"

extern "C" int LLVMFuzzerTestOneInput(const std::uint8_t* data, std::size_t size) {
  using namespace regolith::mapping;
  static const bool registered = [] {
    GDALAllRegister();
    CPLSetErrorHandler(CPLQuietErrorHandler);
    return true;
  }();
  (void)registered;
  const std::string path = "/vsimem/fuzz-input.tif";
  VSILFILE* f = VSIFileFromMemBuffer(path.c_str(), const_cast<GByte*>(data), size, FALSE);
  if (!f) return 0;
  VSIFCloseL(f);
  static const auto frame = GeoFrame::siteCentred("site", "IAU_2015:49900", 18.4, 77.4);
  GridGeometry g;
  g.origin_m = {-16, -16};
  g.resolution_m = 0.5;
  g.rows = g.columns = 64;
  if (!frame.ok()) return 0;
  TerrainMap map(g, *frame, ClassCatalogue::rockAndSand());
  (void)importPriorGeoTiff(map, path, 1.0f);
  (void)readSnapshotGeoTiff(path);
  VSIUnlink(path.c_str());
  return 0;
}
