#include "regolith/sim/Site.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "absl/strings/str_cat.h"
#include "regolith/mapping/Export.h"

namespace regolith::sim {

absl::StatusOr<Site> Site::generate(const SiteOptions& o) {
  if (o.width_m <= 0 || o.height_m <= 0 || o.resolution_m <= 0) {
    return absl::InvalidArgumentError("site width, height and resolution must be > 0");
  }
  if (o.sand_fraction <= 0 || o.sand_fraction >= 1) {
    return absl::InvalidArgumentError("sand_fraction must be in (0, 1)");
  }
  auto frame =
      mapping::GeoFrame::siteCentred("site", o.body_crs, o.latitude0_deg, o.longitude0_deg);
  if (!frame.ok()) return frame.status();
  mapping::GridGeometry g;
  g.resolution_m = o.resolution_m;
  g.columns = static_cast<int>(std::ceil(o.width_m / o.resolution_m));
  g.rows = static_cast<int>(std::ceil(o.height_m / o.resolution_m));
  g.origin_m = Position(-g.columns * o.resolution_m / 2,
                        -g.rows * o.resolution_m / 2);  // centred on the site
  Site site(g, std::move(*frame));

  // Patch field: a sum of signed Gaussian bumps; sand where it exceeds the quantile that gives
  // the requested sand fraction. Boundaries are smooth where bumps are wide, sharp where narrow.
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> ux(g.origin_m.x(), g.max_m().x()),
      uy(g.origin_m.y(), g.max_m().y());
  std::uniform_real_distribution<double> scale(0.5 * o.patch_scale_m, 1.5 * o.patch_scale_m);
  std::uniform_real_distribution<double> sign(-1, 1);
  struct Bump {
    Position c;
    double s, a;
  };
  std::vector<Bump> bumps;
  for (int i = 0; i < o.patches; ++i) bumps.push_back({{ux(rng), uy(rng)}, scale(rng), sign(rng)});
  Eigen::MatrixXd field(g.rows, g.columns);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const Position p = g.centreOf({r, c});
      double v = 0;
      for (const auto& b : bumps) v += b.a * std::exp(-(p - b.c).squaredNorm() / (2 * b.s * b.s));
      field(r, c) = v;
    }
  }
  std::vector<double> values(field.data(), field.data() + field.size());
  std::nth_element(values.begin(),
                   values.begin() + static_cast<long>((1 - o.sand_fraction) * values.size()),
                   values.end());
  const double threshold = values[static_cast<std::size_t>((1 - o.sand_fraction) * values.size())];
  site.classes_ = (field.array() > threshold).cast<int>().matrix();
  // Transition width varies smoothly across the site: some boundaries sharp, some smooth.
  site.sandiness_.resize(g.rows, g.columns);
  std::uniform_real_distribution<double> phase0(0, 2 * M_PI);
  const double wp = phase0(rng);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const Position p = g.centreOf({r, c});
      const double u = 0.5 + 0.5 * std::sin(p.x() / 23.0 + p.y() / 31.0 + wp);
      const double width = o.boundary_sharp + u * (o.boundary_smooth - o.boundary_sharp);
      site.sandiness_(r, c) = static_cast<float>(1.0 / (1.0 + std::exp(-(field(r, c) - threshold) / width)));
    }
  }
  if (o.gravel_fraction > 0) {
    // Gravel: a second, independent patch field over the rock area.
    Eigen::MatrixXd gravel(g.rows, g.columns);
    std::vector<Bump> gb;
    for (int i = 0; i < o.patches; ++i) gb.push_back({{ux(rng), uy(rng)}, scale(rng), sign(rng)});
    std::vector<double> rock_values;
    for (int r = 0; r < g.rows; ++r) {
      for (int c = 0; c < g.columns; ++c) {
        const Position p = g.centreOf({r, c});
        double v = 0;
        for (const auto& b : gb) v += b.a * std::exp(-(p - b.c).squaredNorm() / (2 * b.s * b.s));
        gravel(r, c) = v;
        if (site.classes_(r, c) == kRock) rock_values.push_back(v);
      }
    }
    if (!rock_values.empty()) {
      const auto k = static_cast<std::size_t>((1 - o.gravel_fraction) * rock_values.size());
      std::nth_element(rock_values.begin(), rock_values.begin() + static_cast<long>(std::min(k, rock_values.size() - 1)),
                       rock_values.end());
      const double gt = rock_values[std::min(k, rock_values.size() - 1)];
      for (int r = 0; r < g.rows; ++r) {
        for (int c = 0; c < g.columns; ++c) {
          if (site.classes_(r, c) == kRock && gravel(r, c) > gt) site.classes_(r, c) = kGravel;
        }
      }
      site.has_gravel_ = true;
    }
  }
  // Severity varies smoothly over the site, independently of the class field.
  std::uniform_real_distribution<double> phase(0, 2 * M_PI);
  site.terrain_phase_ = {phase(rng), phase(rng), phase(rng), phase(rng)};
  site.severity_.resize(g.rows, g.columns);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const Position p = g.centreOf({r, c});
      const double s = std::sin(p.x() / 9.0 + site.terrain_phase_[0]) *
                       std::cos(p.y() / 11.0 + site.terrain_phase_[1]);
      site.severity_(r, c) = static_cast<float>(1.0 + 0.4 * s);
    }
  }
  return site;
}

std::vector<std::string> Site::classNames() const {
  if (has_gravel_) return {"rock", "sand", "gravel"};
  return {"rock", "sand"};
}

double Site::sandinessAt(const Position& p) const {
  const auto i = geometry_.indexOf(p);
  return i ? sandiness_(i->row, i->column) : 0.0;
}

int Site::classAt(const Position& p) const {
  const auto i = geometry_.indexOf(p);
  return i ? classes_(i->row, i->column) : kRock;
}

double Site::severityAt(const Position& p) const {
  const auto i = geometry_.indexOf(p);
  return i ? severity_(i->row, i->column) : 1.0;
}

double Site::elevationAt(const Position& p) const {
  return 2.0 * std::sin(p.x() / 30.0 + terrain_phase_[2]) +
         1.5 * std::cos(p.y() / 25.0 + terrain_phase_[3]);
}

absl::Status Site::writeGroundTruth(const std::string& path) const {
  mapping::RasterSet raster;
  raster.geometry = geometry_;
  raster.crs_wkt = frame_.wkt();
  mapping::NamedBand cls{"class", "", classes_.cast<float>()};
  mapping::NamedBand elevation{"elevation", "m", mapping::Layer(geometry_.rows, geometry_.columns)};
  for (int r = 0; r < geometry_.rows; ++r) {
    for (int c = 0; c < geometry_.columns; ++c) {
      elevation.values(r, c) = static_cast<float>(elevationAt(geometry_.centreOf({r, c})));
    }
  }
  raster.bands = {std::move(cls), std::move(elevation)};
  std::string names;
  for (const auto& n : classNames()) names += (names.empty() ? "" : ",") + n;
  raster.metadata["REGOLITH_CLASSES"] = names;
  return mapping::writeGeoTiff(path, raster);
}

}  // namespace regolith::sim
