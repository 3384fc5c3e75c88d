#pragma once
// A named, georeferenced map frame: map metres (x east, y north) in a projected CRS, with
// conversions to and from geographic coordinates of the frame's body (Earth, Moon, Mars...).

#include <Eigen/Core>
#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace regolith::mapping {

struct Geographic {
  double latitude_deg = 0;
  double longitude_deg = 0;
};

class GeoFrame {
 public:
  // A projected CRS in metres, by code ("EPSG:32633") or any definition PROJ accepts.
  // InvalidArgument for an unknown or non-projected CRS.
  static absl::StatusOr<GeoFrame> fromCrs(const std::string& name, const std::string& crs);

  // A site-centred azimuthal equidistant projection on the body of a geographic CRS
  // (e.g. "IAU_2015:49900" Mars, "IAU_2015:30100" Moon, "EPSG:4326" Earth): map (0, 0) is
  // (latitude0, longitude0).
  static absl::StatusOr<GeoFrame> siteCentred(const std::string& name, const std::string& body_crs,
                                              double latitude0_deg, double longitude0_deg);

  absl::StatusOr<Eigen::Vector2d> toMap(const Geographic& g) const;  // [m]
  absl::StatusOr<Geographic> toGeographic(const Eigen::Vector2d& xy_m) const;

  const std::string& name() const;
  const std::string& wkt() const;  // WKT2:2019 of the projected CRS
  // The body's geographic CRS that toGeographic answers in: its code ("IAU_2015:49900") when
  // PROJ knows one, else its WKT2. What GeoJSON of geographic coordinates should declare.
  const std::string& geographicCrs() const;

 private:
  struct Impl;
  explicit GeoFrame(std::shared_ptr<Impl> impl);
  std::shared_ptr<Impl> impl_;  // immutable after construction; PROJ calls are serialised
};

}  // namespace regolith::mapping
