#pragma once
// A simulated, georeferenced site: a ground-truth raster of terrain classes (rock and sand
// patches with smooth boundaries, optionally gravel, bedrock and crust patches inside them)
// over a smooth elevation surface.

#include <cstdint>
#include <string>
#include <vector>

#include "absl/status/status.h"
#include "absl/status/statusor.h"
#include "regolith/mapping/GeoFrame.h"
#include "regolith/mapping/Grid.h"

namespace regolith::sim {

using mapping::Position;

struct SiteOptions {
  double width_m = 120;
  double height_m = 120;
  double resolution_m = 0.5;
  double sand_fraction = 0.4;  // share of the site covered by sand
  int patches = 14;            // Gaussian bumps that shape the patch field
  double patch_scale_m = 12;   // typical patch radius
  // Boundaries: the signal blends from rock to sand over a transition whose width varies over
  // the site between sharp and smooth (in units of the patch field, ~0.6 m to ~4 m).
  double boundary_sharp = 0.05;
  double boundary_smooth = 0.35;
  double gravel_fraction = 0;  // > 0 adds class "gravel" over this share of the rock area
  // > 0 adds class "bedrock" (exposed slab: hard and smooth) over this share of the rock area
  // gravel left, and class "crust" (a cemented crust over sand, which the wheels break) over
  // this share of the sand area. Each comes from its own patch field, drawn after every other
  // draw, so a site without them is the same as before they existed.
  double bedrock_fraction = 0;
  double crust_fraction = 0;
  std::uint64_t seed = 7;
  // Frame: site-centred on this body and origin (default: Mars, Jezero crater).
  std::string body_crs = "IAU_2015:49900";
  double latitude0_deg = 18.4447;
  double longitude0_deg = 77.4508;
};

class Site {
 public:
  static absl::StatusOr<Site> generate(const SiteOptions& options);

  // Terrain kinds (terrainAt). A site's classes are rock and sand, then those of gravel,
  // bedrock and crust it has, in that order; a class's label is its index in classNames(), so
  // rock is 0, sand 1 and gravel 2 whenever the site has gravel.
  static constexpr int kRock = 0;
  static constexpr int kSand = 1;
  static constexpr int kGravel = 2;
  static constexpr int kBedrock = 3;
  static constexpr int kCrust = 4;
  // The name of each class label: rock, sand, then the kinds the site has.
  std::vector<std::string> classNames() const;

  int classAt(const Position& p) const;         // label, nearest cell; rock outside the site
  int terrainAt(const Position& p) const;       // kind (kRock...kCrust), the same way
  double elevationAt(const Position& p) const;  // [m]
  // Per-patch variation in [0.6, 1.4]: how rough this rock or how loose this sand is.
  double severityAt(const Position& p) const;
  // How sand-like the ground responds, in [0, 1]: 0 deep in rock, 1 deep in sand, blending
  // across boundaries. The label stays the hard class; the signal does not.
  double sandinessAt(const Position& p) const;

  const mapping::GridGeometry& geometry() const { return geometry_; }
  const mapping::GeoFrame& frame() const { return frame_; }
  // Labels [rows, columns], row 0 south.
  const Eigen::MatrixXi& classes() const { return classes_; }

  // Ground truth as a GeoTIFF: band "class" (index into classNames()) and band "elevation".
  absl::Status writeGroundTruth(const std::string& path) const;

 private:
  Site(mapping::GridGeometry g, mapping::GeoFrame f) : geometry_(g), frame_(std::move(f)) {}
  mapping::GridGeometry geometry_;
  mapping::GeoFrame frame_;
  Eigen::MatrixXi terrain_;  // kinds
  Eigen::MatrixXi classes_;  // labels
  Eigen::MatrixXf severity_;
  Eigen::MatrixXf sandiness_;
  std::vector<int> kinds_;  // the label of kind k is its index here
  std::vector<double> terrain_phase_;
};

}  // namespace regolith::sim
