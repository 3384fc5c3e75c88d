#include "regolith/mapping/TerrainMap.h"

#include <algorithm>
#include <cmath>
#include <limits>

#include "absl/strings/str_cat.h"
#include "regolith/mapping/MapStore.h"

namespace regolith::mapping {
namespace {

constexpr double kPi = 3.14159265358979323846;
constexpr float kNaN = std::numeric_limits<float>::quiet_NaN();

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

}  // namespace

MapSnapshot::MapSnapshot(GridGeometry geometry, std::shared_ptr<const GeoFrame> frame,
                         ClassCatalogue catalogue, std::uint64_t version,
                         std::shared_ptr<const Cells> cells, float prior_alpha)
    : prior_alpha_(prior_alpha),
      geometry_(geometry),
      frame_(std::move(frame)),
      catalogue_(std::move(catalogue)),
      version_(version),
      cells_(std::move(cells)) {}

std::uint64_t MapSnapshot::observedCells() const {
  return static_cast<std::uint64_t>((cells_->count.array() > 0).count());
}

void MapSnapshot::probabilities(const Index& i, float* out) const {
  float sum = 0;
  for (int k = 0; k < classes(); ++k) sum += out[k] = cells_->alpha[k](i.row, i.column);
  for (int k = 0; k < classes(); ++k) out[k] /= sum;
}

float MapSnapshot::probability(const Index& i, int k) const {
  float sum = 0;
  for (const auto& a : cells_->alpha) sum += a(i.row, i.column);
  return cells_->alpha[k](i.row, i.column) / sum;
}

float MapSnapshot::entropy(const Index& i) const {
  std::vector<float> p(static_cast<std::size_t>(classes()));
  probabilities(i, p.data());
  float h = 0;
  for (float pk : p) {
    if (pk > 0) h -= pk * std::log(pk);
  }
  return h;
}

float MapSnapshot::epistemic(const Index& i) const {
  float sum = 0;
  for (const auto& a : cells_->alpha) sum += a(i.row, i.column);
  return static_cast<float>(classes()) * prior_alpha_ / sum;
}

float MapSnapshot::expectedCost(const Index& i) const {
  std::vector<float> p(static_cast<std::size_t>(classes()));
  probabilities(i, p.data());
  float c = 0;
  for (int k = 0; k < classes(); ++k) c += p[k] * static_cast<float>(catalogue_.classes()[k].cost);
  return c;
}

int MapSnapshot::argmax(const Index& i) const {
  int best = 0;
  for (int k = 1; k < classes(); ++k) {
    if (cells_->alpha[k](i.row, i.column) > cells_->alpha[best](i.row, i.column)) best = k;
  }
  return best;
}

std::string MapSnapshot::layerName(const LayerRequest& request) const {
  switch (request.kind) {
    case LayerKind::kCost:
      return "cost";
    case LayerKind::kEntropy:
      return "entropy";
    case LayerKind::kObservationCount:
      return "observation_count";
    case LayerKind::kClassProbability:
      return absl::StrCat("probability/", catalogue_.classes()[request.class_index].name);
    case LayerKind::kArgmaxClass:
      return "argmax_class";
    case LayerKind::kEpistemic:
      return "epistemic";
    case LayerKind::kElevation:
      return "elevation";
  }
  return "unknown";
}

Layer MapSnapshot::layer(const LayerRequest& request, const CellRange& range) const {
  Layer out(range.rows, range.columns);
  for (int r = 0; r < range.rows; ++r) {
    for (int c = 0; c < range.columns; ++c) {
      const Index i{range.row0 + r, range.column0 + c};
      const bool seen = observed(i);
      float v = kNaN;
      switch (request.kind) {
        case LayerKind::kObservationCount:
          v = cells_->count(i.row, i.column);
          break;
        case LayerKind::kCost:
          if (seen) v = expectedCost(i);
          break;
        case LayerKind::kEntropy:
          if (seen) v = entropy(i);
          break;
        case LayerKind::kClassProbability:
          if (seen) v = probability(i, request.class_index);
          break;
        case LayerKind::kArgmaxClass:
          if (seen) v = static_cast<float>(argmax(i));
          break;
        case LayerKind::kEpistemic:
          v = seen ? epistemic(i) : 1.0f;
          break;
        case LayerKind::kElevation:
          if (seen) v = cells_->elevation_sum(i.row, i.column) / cells_->weight(i.row, i.column);
          break;
      }
      out(r, c) = v;
    }
  }
  return out;
}

TerrainMap::TerrainMap(GridGeometry geometry, GeoFrame frame, ClassCatalogue catalogue,
                       FusionOptions options)
    : geometry_(geometry),
      frame_(std::make_shared<const GeoFrame>(std::move(frame))),
      catalogue_(std::move(catalogue)),
      options_(options),
      cells_(std::make_shared<MapSnapshot::Cells>()) {
  const auto zeros = Layer::Zero(geometry_.rows, geometry_.columns);
  cells_->alpha.assign(catalogue_.size(),
                       Layer::Constant(geometry_.rows, geometry_.columns, options_.prior_alpha));
  cells_->count = cells_->weight = cells_->elevation_sum = zeros;
  cells_->classifier_entropy_sum = cells_->mutual_information_sum = zeros;
}

absl::StatusOr<FusionResult> TerrainMap::fuse(const TerrainObservation& obs) {
  const int K = catalogue_.size();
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
    any_inside = any_inside || geometry_.contains(obs.track_m[t].head<2>());
  }
  if (!any_inside) {
    const auto& p = obs.track_m.front();
    return absl::OutOfRangeError(absl::StrCat("track starting at (", p.x(), ", ", p.y(),
                                              ") m lies entirely outside the map"));
  }

  const double l = options_.footprint_radius_m;
  const double confidence = std::max<double>(
      options_.min_confidence, 1.0 - obs.predictive_entropy / std::log(static_cast<double>(K)));
  // Cells around the track's bounding box, each weighted by its distance to the polyline.
  Eigen::Vector2d lo = obs.track_m.front().head<2>(), hi = lo;
  for (const auto& p : obs.track_m) lo = lo.cwiseMin(p.head<2>()), hi = hi.cwiseMax(p.head<2>());
  auto range = cellsIn(geometry_, {lo.array() - l, hi.array() + l});
  if (!range.ok()) return range.status();

  // A 100 Hz track repeats nearly the same point; a quarter-cell spacing describes the
  // footprint as well and keeps the per-cell distance loop short.
  const std::vector<Eigen::Vector3d> track = thinTrack(obs.track_m, geometry_.resolution_m / 4);

  std::lock_guard lock(mutex_);
  if (cells_.use_count() > 1)
    cells_ = std::make_shared<MapSnapshot::Cells>(*cells_);  // copy-on-write
  auto& cells = *cells_;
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
      const double w = confidence * sparseKernel(d, l);
      if (w <= 0) continue;
      for (int k = 0; k < K; ++k)
        cells.alpha[k](r, c) += static_cast<float>(w * obs.probabilities[k]);
      cells.count(r, c) += 1;
      cells.weight(r, c) += static_cast<float>(w);
      cells.elevation_sum(r, c) += static_cast<float>(w * z);
      cells.classifier_entropy_sum(r, c) += obs.predictive_entropy;
      cells.mutual_information_sum(r, c) += obs.mutual_information;
      ++result.cells_updated;
    }
  }
  if (result.cells_updated > 0) ++version_;
  result.version = version_;
  return result;
}

std::shared_ptr<const MapSnapshot> TerrainMap::snapshot() const {
  std::lock_guard lock(mutex_);
  return std::make_shared<const MapSnapshot>(geometry_, frame_, catalogue_, version_, cells_,
                                             options_.prior_alpha);
}

}  // namespace regolith::mapping
