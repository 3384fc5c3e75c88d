#include "regolith/mapping/TerrainMap.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"

namespace regolith::mapping {

std::uint64_t footprintCellBound(const std::vector<Eigen::Vector3d>& track_m,
                                 double footprint_radius_m, double resolution_m) {
  if (track_m.empty()) return 0;
  double length_m = 0;
  for (std::size_t i = 1; i < track_m.size(); ++i)
    length_m += (track_m[i].head<2>() - track_m[i - 1].head<2>()).norm();
  const double width_m = 2 * footprint_radius_m + 2 * resolution_m;
  const double cells = (length_m + width_m) * width_m / (resolution_m * resolution_m);
  return cells >= 1.8e19 || !std::isfinite(cells) ? UINT64_MAX
                                                  : static_cast<std::uint64_t>(cells) + 1;
}

namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr double kMinKernel = 0.03;

// Sparse kernel of Melkumyan & Ramos, as used by BKI semantic mapping: 1 at d = 0, smoothly 0 at d
// >= l.
double sparseKernel(double d, double l) {
  if (d >= l) return 0;
  const double u = 2 * kPi * d / l;
  return ((2 + std::cos(u)) / 3) * (1 - d / l) + std::sin(u) / (2 * kPi);
}

double distanceToSegment(const Position& p, const Position& a, const Position& b) {
  const Position ab = b - a;
  const double len2 = ab.squaredNorm();
  const double t = len2 > 0 ? std::clamp((p - a).dot(ab) / len2, 0.0, 1.0) : 0.0;
  return (a + t * ab - p).norm();
}

// The checks fuse() documents; OkStatus when `obs` may be fused into a K-class map over `grid`.
absl::Status checkObservation(const TerrainObservation& obs, int K, const GridGeometry& grid) {
  if (static_cast<int>(obs.probabilities.size()) != K) {
    return absl::InvalidArgumentError(
        absl::StrCat("probabilities: expected ", K, " classes, got ", obs.probabilities.size()));
  }
  double sum = 0;
  for (int k = 0; k < K; ++k) {
    const float p = obs.probabilities[k];
    if (!std::isfinite(p) || p < 0 || p > 1) {
      return absl::InvalidArgumentError(
          absl::StrCat("probabilities[", k, "] = ", p, " is not in [0, 1]"));
    }
    sum += p;
  }
  if (std::abs(sum - 1) > 1e-3) {
    return absl::InvalidArgumentError(absl::StrCat("probabilities sum to ", sum, ", not 1"));
  }
  if (!std::isfinite(obs.predictive_entropy) || obs.predictive_entropy < 0) {
    return absl::InvalidArgumentError("predictive_entropy must be finite and >= 0");
  }
  if (obs.track_m.empty()) return absl::InvalidArgumentError("track_m: no positions");
  bool any_inside = false;
  for (std::size_t t = 0; t < obs.track_m.size(); ++t) {
    if (!obs.track_m[t].allFinite()) {
      return absl::InvalidArgumentError(absl::StrCat("track_m[", t, "] is not finite"));
    }
    any_inside = any_inside || grid.contains(obs.track_m[t].head<2>());
  }
  if (!any_inside) {
    const auto& p = obs.track_m.front();
    return absl::OutOfRangeError(absl::StrCat("track starting at (", p.x(), ", ", p.y(),
                                              ") m lies entirely outside the map"));
  }

  return absl::OkStatus();
}

}  // namespace

MapSnapshot::MapSnapshot(GridGeometry geometry, std::shared_ptr<const GeoFrame> frame,
                         ClassCatalogue catalogue, std::uint64_t version,
                         std::shared_ptr<const CellStore> cells, double time_epoch_s)
    : geometry_(geometry),
      frame_(std::move(frame)),
      catalogue_(std::move(catalogue)),
      version_(version),
      cells_(std::move(cells)),
      time_epoch_s_(time_epoch_s) {}

void MapSnapshot::probabilities(const Index& i, float* out) const {
  const auto cell = cells_->cell(i);
  float sum = 0;
  for (int k = 0; k < classes(); ++k) sum += out[k] = cell[CellStore::kAlpha + k];
  for (int k = 0; k < classes(); ++k) out[k] /= sum;
}

bool MapSnapshot::hasPriorEvidence(const CellRange& range) const {
  bool found = false;
  const int K = classes();
  const float alpha0 = priorAlpha();
  constexpr int kT = CellStore::kTileSize, kS = CellStore::kStride;
  cells_->forEachBlock(range,
                       [&](const float* tile, int tr0, int tc0, int r0, int r1, int c0, int c1) {
                         if (!tile || found) return;  // a tile never written is all uniform prior
                         for (int r = r0; r < r1 && !found; ++r) {
                           for (int c = c0; c < c1 && !found; ++c) {
                             const float* cell = tile + (r - tr0) * kT + (c - tc0);
                             if (cell[CellStore::kCount * kS] > 0) continue;
                             for (int k = 0; k < K; ++k)
                               found |= cell[(CellStore::kAlpha + k) * kS] != alpha0;
                           }
                         }
                       });
  return found;
}

float MapSnapshot::probability(const Index& i, int k) const {
  LayerRequest r{LayerKind::kClassProbability, k};
  return value(r, cells_->cell(i));
}

float MapSnapshot::entropy(const Index& i) const {
  return value({LayerKind::kEntropy}, cells_->cell(i));
}

float MapSnapshot::epistemic(const Index& i) const {
  return value({LayerKind::kEpistemic}, cells_->cell(i));
}

float MapSnapshot::expectedCost(const Index& i) const {
  return value({LayerKind::kCost}, cells_->cell(i));
}

int MapSnapshot::argmax(const Index& i) const {
  return static_cast<int>(value({LayerKind::kArgmaxClass}, cells_->cell(i)));
}

std::string layerKindName(LayerKind kind) {
  switch (kind) {
    case LayerKind::kCost:
      return "cost";
    case LayerKind::kEntropy:
      return "entropy";
    case LayerKind::kObservationCount:
      return "observation_count";
    case LayerKind::kClassProbability:
      return "probability";
    case LayerKind::kArgmaxClass:
      return "argmax_class";
    case LayerKind::kEpistemic:
      return "epistemic";
    case LayerKind::kElevation:
      return "elevation";
    case LayerKind::kClassifierEntropy:
      return "classifier_entropy";
    case LayerKind::kMutualInformation:
      return "mutual_information";
    case LayerKind::kLastUpdate:
      return "last_update_s";
    case LayerKind::kRiskCost:
      return "risk_cost";
    case LayerKind::kNovelty:
      return "novelty";
  }
  return "unknown";
}

std::string MapSnapshot::layerName(const LayerRequest& request) const {
  if (request.kind == LayerKind::kClassProbability) {
    return absl::StrCat("probability/", catalogue_.classes()[request.class_index].name);
  }
  return layerKindName(request.kind);
}

TerrainMap::TerrainMap(GridGeometry geometry, GeoFrame frame, ClassCatalogue catalogue,
                       FusionOptions options)
    : geometry_(geometry),
      frame_(std::make_shared<const GeoFrame>(std::move(frame))),
      catalogue_(std::move(catalogue)),
      options_(options),
      cells_(catalogue_.size(), options.prior_alpha),
      prior_cells_(cells_) {}

TerrainMap::TerrainMap(GridGeometry geometry, GeoFrame frame, ClassCatalogue catalogue,
                       FusionOptions options, CellStore cells, std::uint64_t version,
                       double time_epoch_s)
    : geometry_(geometry),
      frame_(std::make_shared<const GeoFrame>(std::move(frame))),
      catalogue_(std::move(catalogue)),
      options_(options),
      cells_(std::move(cells)),
      prior_cells_(cells_),
      version_(version),
      time_epoch_s_(time_epoch_s) {}

absl::StatusOr<FusionResult> TerrainMap::fuse(const TerrainObservation& obs) {
  const int K = catalogue_.size();
  if (auto s = checkObservation(obs, K, geometry_); !s.ok()) return s;
  const double l = options_.footprint_radius_m;
  const double confidence = std::max<double>(
      options_.min_confidence, 1.0 - obs.predictive_entropy / std::log(static_cast<double>(K)));
  // Cells around the track's bounding box, each weighted by its distance to the polyline.
  Eigen::Vector2d lo = obs.track_m.front().head<2>(), hi = lo;
  for (const auto& p : obs.track_m) lo = lo.cwiseMin(p.head<2>()), hi = hi.cwiseMax(p.head<2>());
  auto range = cellsIn(geometry_, {lo.array() - l, hi.array() + l});
  if (!range.ok()) return range.status();

  const std::vector<Eigen::Vector3d>& track = obs.track_m;

  std::lock_guard lock(mutex_);
  const double end_s = static_cast<double>(obs.end_time_ns) * 1e-9;
  if (time_epoch_s_ == 0 && obs.end_time_ns > 0) time_epoch_s_ = end_s;
  const float since_epoch = obs.end_time_ns > 0 ? static_cast<float>(end_s - time_epoch_s_) : 0.f;
  FusionResult result;
  for (int r = range->row0; r < range->row0 + range->rows; ++r) {
    for (int c = range->column0; c < range->column0 + range->columns; ++c) {
      const Position centre = geometry_.centreOf({r, c});
      double d = std::numeric_limits<double>::infinity();
      double z = track.front().z();
      for (std::size_t t = 0; t < track.size(); ++t) {
        const Position a = track[t].head<2>();
        const Position b = track[std::min(t + 1, track.size() - 1)].head<2>();
        const double dt = distanceToSegment(centre, a, b);
        if (dt < d) d = dt, z = track[t].z();
      }
      // The kernel's fringe (k < kMinKernel) carries next to no evidence; counting those cells
      // as observed would fill the map with near-prior cells that look uncertain but sit
      // beside confident ones (under-confident calibration at the footprint's edge).
      const double k = sparseKernel(d, l);
      if (k < kMinKernel) continue;
      const double w = confidence * k;
      float* cell = cells_.mutableCell({r, c});  // copies a tile still shared with a snapshot
      const auto at = [&](int plane) -> float& { return cell[plane * CellStore::kStride]; };
      for (int k = 0; k < K; ++k) {
        at(CellStore::kAlpha + k) += static_cast<float>(w * obs.probabilities[k]);
      }
      at(CellStore::kCount) += 1;
      at(CellStore::kWeight) += static_cast<float>(w);
      at(CellStore::kElevationSum) += static_cast<float>(w * z);
      at(CellStore::kEntropySum) += obs.predictive_entropy;
      at(CellStore::kMutualInfoSum) += obs.mutual_information;
      at(CellStore::kLastUpdate) = std::max(at(CellStore::kLastUpdate), since_epoch);
      if (obs.novel) at(CellStore::kNovelWeight) += static_cast<float>(w);
      ++result.cells_updated;
    }
  }
  if (result.cells_updated > 0) ++version_;
  result.version = version_;
  return result;
}

std::shared_ptr<const MapSnapshot> TerrainMap::snapshot() const {
  std::lock_guard lock(mutex_);
  // Copies the tile table only; tiles stay shared until the map writes into them.
  return std::make_shared<const MapSnapshot>(geometry_, frame_, catalogue_, version_,
                                             std::make_shared<const CellStore>(cells_),
                                             time_epoch_s_);
}

absl::StatusOr<std::uint64_t> TerrainMap::setPrior(const std::vector<Layer>& probabilities,
                                                   float weight) {
  const int K = catalogue_.size();
  if (static_cast<int>(probabilities.size()) != K) {
    return absl::InvalidArgumentError(
        absl::StrCat("prior: ", probabilities.size(), " probability layers for ", K, " classes"));
  }
  for (const auto& l : probabilities) {
    if (l.rows() != geometry_.rows || l.cols() != geometry_.columns) {
      return absl::InvalidArgumentError("prior: layers must cover the map's grid exactly");
    }
  }
  if (!(weight > 0) || !std::isfinite(weight)) {
    return absl::InvalidArgumentError("prior weight must be > 0");
  }
  std::lock_guard lock(mutex_);
  if (version_ > 0) {
    return absl::FailedPreconditionError("prior: the map already holds fused estimates");
  }
  // Validate everything before writing anything: a bad prior leaves the map as it was.
  for (int r = 0; r < geometry_.rows; ++r) {
    for (int c = 0; c < geometry_.columns; ++c) {
      if (std::isnan(probabilities[0](r, c))) continue;
      double sum = 0;
      for (int k = 0; k < K; ++k) {
        const float p = probabilities[k](r, c);
        if (!(p >= 0 && p <= 1)) {
          return absl::InvalidArgumentError(absl::StrCat("prior: probability of class ", k,
                                                         " at row ", r, ", column ", c, " is ", p));
        }
        sum += p;
      }
      if (std::abs(sum - 1) > 1e-3) {
        return absl::InvalidArgumentError(
            absl::StrCat("prior: probabilities at row ", r, ", column ", c, " sum to ", sum));
      }
    }
  }
  std::uint64_t cells = 0;
  const float mass = weight * static_cast<float>(K) * options_.prior_alpha;
  for (int r = 0; r < geometry_.rows; ++r) {
    for (int c = 0; c < geometry_.columns; ++c) {
      if (std::isnan(probabilities[0](r, c))) continue;
      float* cell = cells_.mutableCell({r, c});
      for (int k = 0; k < K; ++k) {
        // A floor keeps every class possible: evidence can still overturn the prior.
        cell[(CellStore::kAlpha + k) * CellStore::kStride] =
            std::max(1e-3f * mass, mass * probabilities[k](r, c));
      }
      ++cells;
    }
  }
  prior_cells_ = cells_;
  return cells;
}

std::uint64_t TerrainMap::reset() {
  std::lock_guard lock(mutex_);
  cells_ = prior_cells_;
  time_epoch_s_ = 0;
  return ++version_;
}

std::size_t TerrainMap::storageBytes() const {
  std::lock_guard lock(mutex_);
  return cells_.bytes();
}

}  // namespace regolith::mapping
