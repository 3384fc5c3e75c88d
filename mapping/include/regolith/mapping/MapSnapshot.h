#pragma once
// An immutable view of the terrain map at one version (TerrainMap::snapshot()), and the derived
// layers it reads. Readers (planner, exports, the service) depend on this header only, not on
// the map that writes.

#include <cstdint>
#include <memory>
#include <string>
#include <vector>

#include "regolith/mapping/CellStore.h"
#include "regolith/mapping/ClassCatalogue.h"
#include "regolith/mapping/GeoFrame.h"
#include "regolith/mapping/Grid.h"

namespace regolith::mapping {

// Which derived layer to read.
enum class LayerKind {
  kCost,               // expected catalogue cost sum_k p_k cost_k
  kEntropy,            // entropy of the expected probabilities [nats]
  kObservationCount,   // estimates fused
  kClassProbability,   // expected probability of one class
  kArgmaxClass,        // most probable class index
  kEpistemic,          // K alpha0 / sum(alpha) in (0, 1], 1 for a never-observed cell
  kElevation,          // weighted mean rover altitude [m]
  kClassifierEntropy,  // mean predictive entropy of the estimates fused into the cell [nats]
  kMutualInformation,  // mean mutual information of those estimates [nats]
  kLastUpdate,         // end of the latest estimate, seconds after the snapshot's time epoch
  kRiskCost,           // expected cost + one standard deviation of the cost over the classes
  kNovelty,            // share of the fused evidence weight from estimates flagged novel, [0, 1]
};

struct LayerRequest {
  LayerKind kind = LayerKind::kCost;
  int class_index = 0;  // for kClassProbability
};

// A layer kind's band name in exports and the API ("cost", "last_update_s", ...); class
// probabilities are "probability" here and "probability/<class>" per band.
std::string layerKindName(LayerKind kind);

// Immutable state of the map at one version.
class MapSnapshot {
 public:
  // time_epoch_s: UNIX time that kLastUpdate counts from (the map's first estimate).
  MapSnapshot(GridGeometry geometry, std::shared_ptr<const GeoFrame> frame,
              ClassCatalogue catalogue, std::uint64_t version,
              std::shared_ptr<const CellStore> cells, double time_epoch_s = 0);

  const GridGeometry& geometry() const { return geometry_; }
  const GeoFrame& frame() const { return *frame_; }
  std::shared_ptr<const GeoFrame> framePtr() const { return frame_; }
  const ClassCatalogue& catalogue() const { return catalogue_; }
  std::uint64_t version() const { return version_; }
  int classes() const { return catalogue_.size(); }
  float priorAlpha() const { return cells_->priorAlpha(); }
  double timeEpochS() const { return time_epoch_s_; }
  const CellStore& cells() const { return *cells_; }

  bool observed(const Index& i) const { return cells_->get(i, CellStore::kCount) > 0; }
  // Whether some never-observed cell of `range` holds other evidence than the uniform prior
  // (an imported prior map): then exports carry it for rehearsal (Export.h).
  bool hasPriorEvidence(const CellRange& range) const;
  std::uint64_t observedCells() const { return cells_->observedCells(); }
  // Expected class probabilities of one cell (prior mean for a never-observed cell).
  void probabilities(const Index& i, float* out) const;
  float probability(const Index& i, int k) const;
  float entropy(const Index& i) const;       // [nats]
  float epistemic(const Index& i) const;     // K alpha0 / sum(alpha): share of evidence still prior
  float expectedCost(const Index& i) const;  // sum_k p_k cost_k
  int argmax(const Index& i) const;

  // A derived layer over the cells of `range`; never-observed cells are NaN except for the
  // observation count (0) and the epistemic share (1).
  Layer layer(const LayerRequest& request, const CellRange& range) const;
  // How layers show never-observed cells: masked as layer() does, or derived from their
  // evidence like any other cell (the prior: uniform, or an imported prior map), as the planner
  // prices them; there the statistics of fused estimates are NaN (elevation, classifier
  // entropy, mutual information) or 0 (count, last update).
  enum class Unobserved { kMasked, kEvidence };
  // Several layers in one pass over the range's tiles (in parallel for large ranges).
  std::vector<Layer> layers(const std::vector<LayerRequest>& requests, const CellRange& range,
                            Unobserved unobserved = Unobserved::kMasked) const;
  // One layer in GDAL's order, for exports: range.rows lines of range.columns values, the
  // northern-most line first (cell (r, c) of the range at [(range.rows - 1 - r) * columns + c]);
  // never-observed cells as in layer().
  void layerNorthUp(const LayerRequest& request, const CellRange& range, float* north_up) const;
  std::string layerName(const LayerRequest& request) const;

 private:
  float value(const LayerRequest& request, const CellStore::CellRef& cell) const;
  // Layers.cpp: band b of `requests` into out[b], column-major or north-up.
  void extract(const std::vector<LayerRequest>& requests, const CellRange& range,
               const std::vector<float*>& out, bool north_up, Unobserved unobserved) const;

  GridGeometry geometry_;
  std::shared_ptr<const GeoFrame> frame_;
  ClassCatalogue catalogue_;
  std::uint64_t version_;
  std::shared_ptr<const CellStore> cells_;
  double time_epoch_s_;
};

}  // namespace regolith::mapping
