#include "regolith/mapping/GeoFrame.h"

#include <proj.h>

#include <cmath>
#include <mutex>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace regolith::mapping {

struct GeoFrame::Impl {
  std::string name;
  std::string wkt;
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
  PJ* body = proj_create(ctx, body_crs.c_str());
  if (!body) {
    const auto err = lastError(ctx);
    proj_context_destroy(ctx);
    return absl::InvalidArgumentError(absl::StrCat("body CRS '", body_crs, "': ", err));
  }
  PJ* ellipsoid = proj_get_ellipsoid(ctx, body);
  double a = 0, b = 0, inv_f = 0;
  int computed = 0;
  const bool ok =
      ellipsoid && proj_ellipsoid_get_parameters(ctx, ellipsoid, &a, &b, &computed, &inv_f);
  if (ellipsoid) proj_destroy(ellipsoid);
  proj_destroy(body);
  proj_context_destroy(ctx);
  if (!ok)
    return absl::InvalidArgumentError(absl::StrCat("body CRS '", body_crs, "' has no ellipsoid"));
  const auto definition = absl::StrFormat(
      "+proj=aeqd +lat_0=%.12f +lon_0=%.12f +x_0=0 +y_0=0 +a=%.4f +b=%.4f +units=m +no_defs "
      "+type=crs",
      latitude0_deg, longitude0_deg, a, b);
  return fromCrs(name, definition);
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

}  // namespace regolith::mapping
