#pragma once
// Lines on a body (routes, driven tracks) as a GeoPackage layer through GDAL/OGR, in the body's
// geographic CRS, for GIS tools that prefer it to GeoJSON.

#include <map>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "regolith/mapping/GeoFrame.h"

namespace regolith::mapping {

struct GeoLine {
  std::vector<Geographic> points;              // longitude, latitude [deg] on the body
  std::map<std::string, double> numbers;       // attribute fields (Real)
  std::map<std::string, std::string> strings;  // attribute fields (String)
};

// Writes (replacing) `path` with one layer `layer` of LineString features in `crs` (a PROJ
// identifier such as "IAU_2015:49900", or WKT). Every line's attributes become fields; a line
// without one of them leaves it null. InvalidArgument for an unknown CRS or a line of fewer
// than two points, PermissionDenied when the file cannot be written.
absl::Status writeGeoPackageLines(const std::string& path, const std::string& layer,
                                  const std::string& crs, const std::vector<GeoLine>& lines);

}  // namespace regolith::mapping
