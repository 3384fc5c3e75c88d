#include "regolith/sim/Site.h"

#include <algorithm>
#include <cmath>
#include <random>
#include <tuple>
#include <utility>

#include "absl/strings/str_cat.h"
#include "regolith/mapping/Export.h"

namespace regolith::sim {

namespace {

// A patch field: a sum of signed Gaussian bumps (centre, width, amplitude).
struct Bump {
  Position c;
  double s, a;
};

template <typename Uniform>
std::vector<Bump> randomBumps(int count, Uniform& ux, Uniform& uy, Uniform& scale, Uniform& sign,
                              std::mt19937_64& rng) {
  std::vector<Bump> bumps;
  for (int i = 0; i < count; ++i) bumps.push_back({{ux(rng), uy(rng)}, scale(rng), sign(rng)});
  return bumps;
}

Eigen::MatrixXd bumpField(const mapping::GridGeometry& g, const std::vector<Bump>& bumps) {
  Eigen::MatrixXd field(g.rows, g.columns);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const Position p = g.centreOf({r, c});
      double v = 0;
      for (const auto& b : bumps) v += b.a * std::exp(-(p - b.c).squaredNorm() / (2 * b.s * b.s));
      field(r, c) = v;
    }
  }
  return field;
}

// The value of `values` below which a `fraction` of them lie (values is reordered).
double quantile(std::vector<double>& values, double fraction) {
  const auto k = std::min(static_cast<std::size_t>(fraction * values.size()), values.size() - 1);
  std::nth_element(values.begin(), values.begin() + static_cast<long>(k), values.end());
  return values[k];
}

// How sand-like each cell is (a logistic of the field across the sand threshold); the
// transition width varies smoothly across the site: some boundaries sharp, some smooth.
Eigen::MatrixXf sandinessOf(const mapping::GridGeometry& g, const Eigen::MatrixXd& field,
                            double threshold, const SiteOptions& o, double phase) {
  Eigen::MatrixXf sandiness(g.rows, g.columns);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const Position p = g.centreOf({r, c});
      const double u = 0.5 + 0.5 * std::sin(p.x() / 23.0 + p.y() / 31.0 + phase);
      const double width = o.boundary_sharp + u * (o.boundary_smooth - o.boundary_sharp);
      sandiness(r, c) =
          static_cast<float>(1.0 / (1.0 + std::exp(-(field(r, c) - threshold) / width)));
    }
  }
  return sandiness;
}

// Turns the `fraction` of the `from` cells where an independent `field` is highest into `to`
// (gravel and bedrock out of rock, crust out of sand); false when there is no `from` cell.
bool carve(Eigen::MatrixXi& terrain, const Eigen::MatrixXd& field, int from, int to,
           double fraction) {
  std::vector<double> values;
  for (int r = 0; r < terrain.rows(); ++r) {
    for (int c = 0; c < terrain.cols(); ++c) {
      if (terrain(r, c) == from) values.push_back(field(r, c));
    }
  }
  if (values.empty()) return false;
  const double above = quantile(values, 1 - fraction);
  for (int r = 0; r < terrain.rows(); ++r) {
    for (int c = 0; c < terrain.cols(); ++c) {
      if (terrain(r, c) == from && field(r, c) > above) terrain(r, c) = to;
    }
  }
  return true;
}

const char* kindName(int kind) {
  static constexpr const char* kNames[] = {"rock", "sand", "gravel", "bedrock", "crust"};
  return kNames[kind];
}

// Severity varies smoothly over the site, independently of the class field.
Eigen::MatrixXf severityOf(const mapping::GridGeometry& g, const std::vector<double>& phase) {
  Eigen::MatrixXf severity(g.rows, g.columns);
  for (int r = 0; r < g.rows; ++r) {
    for (int c = 0; c < g.columns; ++c) {
      const Position p = g.centreOf({r, c});
      const double s = std::sin(p.x() / 9.0 + phase[0]) * std::cos(p.y() / 11.0 + phase[1]);
      severity(r, c) = static_cast<float>(1.0 + 0.4 * s);
    }
  }
  return severity;
}

}  // namespace

absl::StatusOr<Site> Site::generate(const SiteOptions& o) {
  if (o.width_m <= 0 || o.height_m <= 0 || o.resolution_m <= 0) {
    return absl::InvalidArgumentError("site width, height and resolution must be > 0");
  }
  if (o.sand_fraction <= 0 || o.sand_fraction >= 1) {
    return absl::InvalidArgumentError("sand_fraction must be in (0, 1)");
  }
  for (const auto& [name, f] : {std::pair{"gravel_fraction", o.gravel_fraction},
                                {"bedrock_fraction", o.bedrock_fraction},
                                {"crust_fraction", o.crust_fraction}}) {
    if (!(f >= 0 && f < 1)) {
      return absl::InvalidArgumentError(absl::StrCat(name, " must be in [0, 1), not ", f));
    }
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

  // Sand where the patch field exceeds the quantile that gives the requested sand fraction.
  // Boundaries are smooth where bumps are wide, sharp where narrow.
  std::mt19937_64 rng(o.seed);
  std::uniform_real_distribution<double> ux(g.origin_m.x(), g.max_m().x()),
      uy(g.origin_m.y(), g.max_m().y());
  std::uniform_real_distribution<double> scale(0.5 * o.patch_scale_m, 1.5 * o.patch_scale_m);
  std::uniform_real_distribution<double> sign(-1, 1);
  const Eigen::MatrixXd field = bumpField(g, randomBumps(o.patches, ux, uy, scale, sign, rng));
  std::vector<double> values(field.data(), field.data() + field.size());
  const double threshold = quantile(values, 1 - o.sand_fraction);
  site.terrain_ = (field.array() > threshold).cast<int>().matrix();  // kRock 0, kSand 1
  std::uniform_real_distribution<double> phase0(0, 2 * M_PI);
  site.sandiness_ = sandinessOf(g, field, threshold, o, phase0(rng));
  site.kinds_ = {kRock, kSand};
  if (o.gravel_fraction > 0) {
    const auto gravel = bumpField(g, randomBumps(o.patches, ux, uy, scale, sign, rng));
    if (carve(site.terrain_, gravel, kRock, kGravel, o.gravel_fraction))
      site.kinds_.push_back(kGravel);
  }
  std::uniform_real_distribution<double> phase(0, 2 * M_PI);
  site.terrain_phase_ = {phase(rng), phase(rng), phase(rng), phase(rng)};
  site.severity_ = severityOf(g, site.terrain_phase_);
  for (const auto& [kind, from, fraction] :
       {std::tuple{kBedrock, kRock, o.bedrock_fraction}, {kCrust, kSand, o.crust_fraction}}) {
    if (fraction <= 0) continue;
    const auto patches = bumpField(g, randomBumps(o.patches, ux, uy, scale, sign, rng));
    if (carve(site.terrain_, patches, from, kind, fraction)) site.kinds_.push_back(kind);
  }
  std::vector<int> label_of(kCrust + 1, 0);
  for (std::size_t i = 0; i < site.kinds_.size(); ++i)
    label_of[static_cast<std::size_t>(site.kinds_[i])] = static_cast<int>(i);
  site.classes_ = site.terrain_.unaryExpr(
      [&label_of](int kind) { return label_of[static_cast<std::size_t>(kind)]; });
  return site;
}

std::vector<std::string> Site::classNames() const {
  std::vector<std::string> names;
  for (int kind : kinds_) names.emplace_back(kindName(kind));
  return names;
}

double Site::sandinessAt(const Position& p) const {
  const auto i = geometry_.indexOf(p);
  return i ? sandiness_(i->row, i->column) : 0.0;
}

int Site::classAt(const Position& p) const {
  const auto i = geometry_.indexOf(p);
  return i ? classes_(i->row, i->column) : kRock;
}

int Site::terrainAt(const Position& p) const {
  const auto i = geometry_.indexOf(p);
  return i ? terrain_(i->row, i->column) : kRock;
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
