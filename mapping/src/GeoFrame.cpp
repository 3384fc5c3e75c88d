#include "regolith/mapping/GeoFrame.h"

#include <proj.h>
#include <proj_experimental.h>

#include <cmath>
#include <mutex>

#include "absl/strings/str_cat.h"

namespace regolith::mapping {

struct GeoFrame::Impl {
  std::string name;
  std::string wkt;
  std::string geographic_crs;
  PJ_CONTEXT* ctx = nullptr;
  PJ* projected = nullptr;
  PJ* to_map = nullptr;  // geographic (lon, lat in degrees) -> map metres
  std::mutex mutex;      // a PJ_CONTEXT is not thread-safe

  ~Impl() {
    if (to_map) proj_destroy(to_map);
    if (projected) proj_destroy(projected);
    if (ctx) proj_context_destroy(ctx);
  }
};

namespace {

std::string lastError(PJ_CONTEXT* ctx) {
  return proj_context_errno_string(ctx, proj_context_errno(ctx));
}

}  // namespace

GeoFrame::GeoFrame(std::shared_ptr<Impl> impl) : impl_(std::move(impl)) {}

absl::StatusOr<GeoFrame> GeoFrame::fromCrs(const std::string& name, const std::string& crs) {
  auto impl = std::make_shared<Impl>();
  impl->name = name;
  impl->ctx = proj_context_create();
  proj_log_level(impl->ctx, PJ_LOG_NONE);
  impl->projected = proj_create(impl->ctx, crs.c_str());
  if (!impl->projected) {
    return absl::InvalidArgumentError(absl::StrCat("CRS '", crs, "': ", lastError(impl->ctx)));
  }
  if (proj_get_type(impl->projected) != PJ_TYPE_PROJECTED_CRS) {
    return absl::InvalidArgumentError(
        absl::StrCat("CRS '", crs, "' is not a projected CRS in metres"));
  }
  PJ* geographic = proj_crs_get_geodetic_crs(impl->ctx, impl->projected);
  if (!geographic) {
    return absl::InvalidArgumentError(absl::StrCat("CRS '", crs, "' has no geodetic CRS"));
  }
  const char* auth = proj_get_id_auth_name(geographic, 0);
  const char* code = proj_get_id_code(geographic, 0);
  if (auth && code) {
    impl->geographic_crs = absl::StrCat(auth, ":", code);
  } else if (const char* g = proj_as_wkt(impl->ctx, geographic, PJ_WKT2_2019, nullptr)) {
    impl->geographic_crs = g;
  }
  PJ* raw =
      proj_create_crs_to_crs_from_pj(impl->ctx, geographic, impl->projected, nullptr, nullptr);
  proj_destroy(geographic);
  if (!raw) {
    return absl::InvalidArgumentError(
        absl::StrCat("CRS '", crs, "': no transformation: ", lastError(impl->ctx)));
  }
  // Longitude, latitude order in degrees whatever the CRS axis order says.
  impl->to_map = proj_normalize_for_visualization(impl->ctx, raw);
  proj_destroy(raw);
  if (!impl->to_map)
    return absl::InternalError(absl::StrCat("CRS '", crs, "': ", lastError(impl->ctx)));
  const char* wkt = proj_as_wkt(impl->ctx, impl->projected, PJ_WKT2_2019, nullptr);
  impl->wkt = wkt ? wkt : "";
  return GeoFrame(std::move(impl));
}

absl::StatusOr<GeoFrame> GeoFrame::siteCentred(const std::string& name, const std::string& body_crs,
                                               double latitude0_deg, double longitude0_deg) {
  if (!std::isfinite(latitude0_deg) || std::abs(latitude0_deg) > 90 ||
      !std::isfinite(longitude0_deg) || std::abs(longitude0_deg) > 360) {
    return absl::InvalidArgumentError(absl::StrCat("site origin (", latitude0_deg, ", ",
                                                   longitude0_deg,
                                                   ") is not a valid latitude/longitude"));
  }
  PJ_CONTEXT* ctx = proj_context_create();
  proj_log_level(ctx, PJ_LOG_NONE);
  // Build the projected CRS on the body's own geodetic CRS, so exports keep the body and datum
  // (e.g. "Mars (2015) - Sphere") rather than an anonymous ellipsoid.
  PJ* body = proj_create(ctx, body_crs.c_str());
  PJ* geodetic = body ? proj_crs_get_geodetic_crs(ctx, body) : nullptr;
  std::string wkt, error;
  if (!geodetic) {
    error =
        absl::StrCat("body CRS '", body_crs, "': ", body ? "has no geodetic CRS" : lastError(ctx));
  } else {
    PJ* conversion = proj_create_conversion_azimuthal_equidistant(
        ctx, latitude0_deg, longitude0_deg, 0, 0, "Degree", 0.0174532925199433, "Metre", 1.0);
    PJ* cs = proj_create_cartesian_2D_cs(ctx, PJ_CART2D_EASTING_NORTHING, "Metre", 1.0);
    PJ* projected = (conversion && cs) ? proj_create_projected_crs(
                                             ctx, absl::StrCat(name, " (site-centred)").c_str(),
                                             geodetic, conversion, cs)
                                       : nullptr;
    const char* text = projected ? proj_as_wkt(ctx, projected, PJ_WKT2_2019, nullptr) : nullptr;
    if (text) {
      wkt = text;
    } else {
      error = absl::StrCat("cannot build a site-centred CRS on '", body_crs, "': ", lastError(ctx));
    }
    for (PJ* p : {projected, cs, conversion}) {
      if (p) proj_destroy(p);
    }
    proj_destroy(geodetic);
  }
  if (body) proj_destroy(body);
  proj_context_destroy(ctx);
  if (!error.empty()) return absl::InvalidArgumentError(error);
  return fromCrs(name, wkt);
}

absl::StatusOr<Eigen::Vector2d> GeoFrame::toMap(const Geographic& g) const {
  std::lock_guard lock(impl_->mutex);
  PJ_COORD c = proj_coord(g.longitude_deg, g.latitude_deg, 0, 0);
  c = proj_trans(impl_->to_map, PJ_FWD, c);
  if (!std::isfinite(c.xy.x) || !std::isfinite(c.xy.y)) {
    return absl::OutOfRangeError(absl::StrCat("(", g.latitude_deg, ", ", g.longitude_deg,
                                              ") is outside the valid area of frame ",
                                              impl_->name));
  }
  return Eigen::Vector2d(c.xy.x, c.xy.y);
}

absl::StatusOr<Geographic> GeoFrame::toGeographic(const Eigen::Vector2d& xy_m) const {
  std::lock_guard lock(impl_->mutex);
  PJ_COORD c = proj_coord(xy_m.x(), xy_m.y(), 0, 0);
  c = proj_trans(impl_->to_map, PJ_INV, c);
  if (!std::isfinite(c.lp.lam) || !std::isfinite(c.lp.phi)) {
    return absl::OutOfRangeError(absl::StrCat(
        "(", xy_m.x(), ", ", xy_m.y(), ") m is outside the valid area of frame ", impl_->name));
  }
  return Geographic{c.lp.phi, c.lp.lam};
}

const std::string& GeoFrame::name() const { return impl_->name; }
const std::string& GeoFrame::wkt() const { return impl_->wkt; }
const std::string& GeoFrame::geographicCrs() const { return impl_->geographic_crs; }

}  // namespace regolith::mapping
