#pragma once
// The georeferenced terrain map: per-cell Dirichlet evidence over K classes, fused from
// uncertain window estimates along the ground the rover covered.
//
// Fusion rule (in the spirit of Bayesian kernel inference, Gan et al. 2020): an estimate with
// mean probabilities p and predictive entropy H adds  w * p  to the evidence alpha of every
// cell whose centre lies within `footprint_radius_m` of the rover's track during the window,
// with  w = max(min_confidence, 1 - H / log K) * k(d),  k the sparse kernel
//   k(d) = ((2 + cos(2 pi d / l)) / 3) (1 - d / l) + sin(2 pi d / l) / (2 pi),  d < l,
// d the distance from the cell centre to the track and l the footprint radius; cells on the
// kernel's fringe (k < 0.03, d > ~0.7 l) are left alone. Confident estimates near the wheels
// count most; an uncertain window moves the cell little.
// Every cell starts at the prior alpha_k = prior_alpha.
//
// Storage is sparse and tiled (CellStore): memory grows with the ground visited. Readers take
// immutable snapshots that share tiles with the map; the next write into a shared tile copies
// that tile only, so a planner or an export never sees the map change under it and a snapshot
// costs one pointer per visited tile.

#include <cstdint>
#include <memory>
#include <mutex>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/mapping/CellStore.h"
#include "regolith/mapping/ClassCatalogue.h"
#include "regolith/mapping/GeoFrame.h"
#include "regolith/mapping/Grid.h"
#include "regolith/mapping/MapSnapshot.h"

namespace regolith::mapping {

struct FusionOptions {
  double footprint_radius_m = 0.75;
  float prior_alpha = 0.05f;  // small, so a few confident estimates dominate the prior
  float min_confidence = 0.05f;
};

// An upper bound on the cells fuse() writes for a track: the capsule of radius
// `footprint_radius_m` swept along it, widened by a cell on every side. Callers that take tracks
// from outside check it before fusing (cells written grow with the track's length).
std::uint64_t footprintCellBound(const std::vector<Eigen::Vector3d>& track_m,
                                 double footprint_radius_m, double resolution_m);

// One classified window: where the rover was and what the classifier said.
struct TerrainObservation {
  std::vector<Eigen::Vector3d> track_m;  // rover positions (x, y, z) [m] during the window
  std::vector<float> probabilities;      // K, each in [0, 1], summing to 1
  float predictive_entropy = 0;          // [nats]
  float mutual_information = 0;          // [nats]
  std::int64_t end_time_ns = 0;          // end of the window [ns since the UNIX epoch]
  // The classifier found the window unlike its training terrain (entropy above the model's
  // novelty threshold): its evidence is fused as usual and also counted in the novelty layer.
  bool novel = false;
};

struct FusionResult {
  int cells_updated = 0;
  std::uint64_t version = 0;
};

class TerrainMap {
 public:
  TerrainMap(GridGeometry geometry, GeoFrame frame, ClassCatalogue catalogue,
             FusionOptions options = {});
  // Continues from existing evidence (a loaded snapshot, a prior map); `cells` must have the
  // catalogue's class count and options.prior_alpha as its prior.
  TerrainMap(GridGeometry geometry, GeoFrame frame, ClassCatalogue catalogue, FusionOptions options,
             CellStore cells, std::uint64_t version = 0, double time_epoch_s = 0);

  // InvalidArgument for a wrong class count, probabilities that are not finite, outside [0, 1]
  // or do not sum to 1 (tolerance 1e-3), or a non-finite position; OutOfRange when no track
  // point lies inside the map. A rejected observation leaves the map unchanged. The track is
  // used as given: DurableMap thins tracks once (thinTrack, a quarter cell) before it stores and
  // fuses them, so a replay fuses exactly what was stored.
  absl::StatusOr<FusionResult> fuse(const TerrainObservation& observation);

  // A prior map (e.g. from orbital imagery): class probabilities per cell that replace the
  // uniform prior, alpha_k = weight * K * prior_alpha * p_k, so weight 1 has the uniform prior's
  // mass and proprioceptive evidence refines it. `probabilities` holds K layers over the map's
  // grid; NaN cells keep the uniform prior. FailedPrecondition once estimates were fused;
  // InvalidArgument for a shape mismatch or probabilities outside [0, 1] / not summing to 1.
  // Returns the number of cells given a prior. Prior cells stay "never observed".
  absl::StatusOr<std::uint64_t> setPrior(const std::vector<Layer>& probabilities, float weight);

  std::shared_ptr<const MapSnapshot> snapshot() const;
  // Drops every fused estimate: the map returns to its prior (the prior map, if one was set)
  // under a new version, so readers and watchers see the change. Returns that version.
  std::uint64_t reset();
  std::size_t storageBytes() const;
  const GridGeometry& geometry() const { return geometry_; }
  const GeoFrame& frame() const { return *frame_; }
  const ClassCatalogue& catalogue() const { return catalogue_; }
  const FusionOptions& options() const { return options_; }

 private:
  GridGeometry geometry_;
  std::shared_ptr<const GeoFrame> frame_;
  ClassCatalogue catalogue_;
  FusionOptions options_;
  mutable std::mutex mutex_;
  CellStore cells_;
  CellStore prior_cells_;  // what reset() returns to; shares its tiles with the map's until written
  std::uint64_t version_ = 0;
  double time_epoch_s_ = 0;  // UNIX time of the first estimate with a time; 0 before
};

}  // namespace regolith::mapping
