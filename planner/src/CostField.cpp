#include "regolith/planner/CostField.h"

#include <sys/mman.h>

#include <algorithm>
#include <atomic>
#include <cmath>
#include <cstdint>
#include <functional>
#include <limits>
#include <thread>

#include "GridTraversal.h"
#include "absl/strings/str_cat.h"

namespace regolith::planner {

const char* policyName(UnknownCellPolicy policy) {
  return policy == UnknownCellPolicy::kForbidden ? "forbidden" : "prior";
}
const char* policyName(NovelCellPolicy policy) {
  return policy == NovelCellPolicy::kTrust ? "trust" : "unknown";
}
std::optional<UnknownCellPolicy> unknownCellPolicyFromName(std::string_view name) {
  for (auto p : {UnknownCellPolicy::kPrior, UnknownCellPolicy::kForbidden}) {
    if (name == policyName(p)) return p;
  }
  return std::nullopt;
}
std::optional<NovelCellPolicy> novelCellPolicyFromName(std::string_view name) {
  for (auto p : {NovelCellPolicy::kAsUnknown, NovelCellPolicy::kTrust}) {
    if (name == policyName(p)) return p;
  }
  return std::nullopt;
}
namespace {
constexpr double kInf = std::numeric_limits<double>::infinity();

// Fresh layers of a large map are first touched while pricing: with 4 KiB pages that is one
// page fault per 1 024 cells, most of a 4096^2 build on a VM. Transparent huge pages (when the
// kernel offers them on request) cut the faults 512-fold. A hint only; no effect if refused.
void adviseHugePages(void* data, std::size_t bytes) {
#ifdef MADV_HUGEPAGE
  constexpr std::size_t kHuge = 2 << 20;
  if (bytes < 4 * kHuge) return;
  const auto begin = (reinterpret_cast<std::uintptr_t>(data) + kHuge - 1) & ~(kHuge - 1);
  const auto end = (reinterpret_cast<std::uintptr_t>(data) + bytes) & ~(kHuge - 1);
  if (end > begin) madvise(reinterpret_cast<void*>(begin), end - begin, MADV_HUGEPAGE);
#else
  (void)data, (void)bytes;
#endif
}
absl::Status checkCostOptions(const CostOptions& options) {
  if (!(options.cvar_alpha >= 0 && options.cvar_alpha <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("cvar_alpha must be in (0, 1] or 0 for the mean, got ", options.cvar_alpha));
  }
  if (!(options.novelty_share > 0 && options.novelty_share <= 1)) {
    return absl::InvalidArgumentError(
        absl::StrCat("novelty_share must be in (0, 1], got ", options.novelty_share));
  }
  if (!std::isfinite(options.risk_weight) || options.risk_weight < 0) {
    return absl::InvalidArgumentError(
        absl::StrCat("risk_weight must be >= 0, got ", options.risk_weight));
  }
  return absl::OkStatus();
}

// Runs fn(stripe, scratch) for every stripe, on up to one thread per core (at most 8); each
// thread has its own scratch of `scratch_size` doubles.
void forEachStripe(int stripes, int scratch_size,
                   const std::function<void(int, std::vector<double>&)>& fn) {
  const int threads = static_cast<int>(std::clamp(std::thread::hardware_concurrency(), 1u, 8u));
  if (threads == 1 || stripes < 4) {
    std::vector<double> scratch(static_cast<std::size_t>(scratch_size));
    for (int i = 0; i < stripes; ++i) fn(i, scratch);
    return;
  }
  std::atomic<int> next{0};
  std::vector<std::thread> pool;
  for (int t = 0; t < std::min(threads, stripes); ++t) {
    pool.emplace_back([&] {
      std::vector<double> scratch(static_cast<std::size_t>(scratch_size));
      for (int i = next++; i < stripes; i = next++) fn(i, scratch);
    });
  }
  for (auto& t : pool) t.join();
}

}  // namespace

double conditionalValueAtRisk(const std::vector<double>& p, const std::vector<double>& costs,
                              double alpha) {
  std::vector<std::size_t> order(costs.size());
  for (std::size_t k = 0; k < order.size(); ++k) order[k] = k;
  std::sort(order.begin(), order.end(),
            [&](std::size_t a, std::size_t b) { return costs[a] > costs[b]; });
  double mass = 0, sum = 0;
  for (std::size_t k : order) {
    const double take = std::min(p[k], alpha - mass);
    if (take <= 0) break;
    sum += take * costs[k];
    mass += take;
  }
  return mass > 0 ? sum / mass : 0;
}

CostField::CostField(std::shared_ptr<const mapping::MapSnapshot> snapshot, CostOptions options)
    : snapshot_(std::move(snapshot)), options_(options) {}

absl::StatusOr<CostField> CostField::build(std::shared_ptr<const mapping::MapSnapshot> snapshot,
                                           const CostOptions& options) {
  if (auto st = checkCostOptions(options); !st.ok()) return st;
  CostField f(std::move(snapshot), options);
  const auto& s = *f.snapshot_;
  const auto& g = s.geometry();
  const double log_k = std::log(static_cast<double>(s.classes()));
  const int K = s.classes();
  std::vector<double> costs(K), uniform(K, 1.0 / K);
  double mean_cost = 0;
  for (int k = 0; k < K; ++k) {
    costs[k] = s.catalogue().classes()[k].cost;
    mean_cost += costs[k] / K;
  }
  const bool novel_as_unknown = options.novel_cells == NovelCellPolicy::kAsUnknown;
  f.cost_.resize(g.rows, g.columns);
  f.expected_.resize(g.rows, g.columns);
  f.uncertainty_.resize(g.rows, g.columns);
  f.blocked_.resize(g.rows, g.columns);
  f.unknown_.resize(g.rows, g.columns);
  adviseHugePages(f.cost_.data(), f.cost_.size() * sizeof(float));
  adviseHugePages(f.expected_.data(), f.expected_.size() * sizeof(float));
  adviseHugePages(f.uncertainty_.data(), f.uncertainty_.size() * sizeof(float));
  adviseHugePages(f.blocked_.data(), f.blocked_.size());
  adviseHugePages(f.unknown_.data(), f.unknown_.size());
  // Every cell priced from its evidence, never-observed ones included: by their prior (the
  // catalogue mean under the uniform prior, an imported prior map's cost otherwise) with
  // maximal uncertainty. Extracted a stripe of rows at a time to bound the scratch memory.
  using mapping::LayerKind;
  std::vector<mapping::LayerRequest> requests = {{LayerKind::kObservationCount},
                                                 {LayerKind::kCost},
                                                 {LayerKind::kEntropy},
                                                 {LayerKind::kArgmaxClass},
                                                 {LayerKind::kNovelty}};
  if (options.cvar_alpha > 0) {  // of the cell's distribution: posterior, or its prior
    for (int k = 0; k < K; ++k) requests.push_back({LayerKind::kClassProbability, k});
  }
  // Stripes of rows in parallel, one per hardware thread at a time: each writes only its rows.
  constexpr int kStripeRows = 128;
  const auto price = [&](int r0, std::vector<double>& p) {
    const mapping::CellRange stripe{r0, 0, std::min(kStripeRows, g.rows - r0), g.columns, {}};
    const auto layers = s.layers(requests, stripe, mapping::MapSnapshot::Unobserved::kEvidence);
    for (int c = 0; c < g.columns; ++c) {
      for (int r = 0; r < stripe.rows; ++r) {
        const bool novel =
            novel_as_unknown && layers[0](r, c) > 0 && layers[4](r, c) >= options.novelty_share;
        const bool seen = layers[0](r, c) > 0 && !novel;
        // A novel cell forgets its evidence: the uniform prior's mean cost (never-observed cells
        // keep theirs, which an imported prior map may have set).
        const double expected = novel ? mean_cost : layers[1](r, c);
        const double u = seen ? std::clamp(layers[2](r, c) / log_k, 0.0, 1.0) : 1.0;
        const bool lethal =
            seen && s.catalogue().classes()[static_cast<std::size_t>(layers[3](r, c))].lethal;
        const bool blocked =
            lethal || (!seen && options.unknown_cells == UnknownCellPolicy::kForbidden);
        double priced = expected;
        if (options.cvar_alpha > 0) {
          for (int k = 0; k < K; ++k) p[k] = layers[5 + k](r, c);
          priced = conditionalValueAtRisk(novel ? uniform : p, costs, options.cvar_alpha);
        }
        f.expected_(r0 + r, c) = static_cast<float>(expected);
        f.uncertainty_(r0 + r, c) = static_cast<float>(u);
        f.cost_(r0 + r, c) = static_cast<float>(priced + options.risk_weight * u);
        f.blocked_(r0 + r, c) = blocked;
        f.unknown_(r0 + r, c) = !seen;
      }
    }
  };
  forEachStripe((g.rows + kStripeRows - 1) / kStripeRows, K,
                [&](int i, std::vector<double>& p) { price(i * kStripeRows, p); });
  const float cheapest =
      f.blocked_.select(std::numeric_limits<float>::infinity(), f.cost_).minCoeff();
  f.min_cost_per_m_ = std::isfinite(cheapest) ? 1.0 + std::max(0.0f, cheapest) : 1.0;
  return f;
}

mapping::Layer CostField::costPerMetre() const {
  return blocked_.select(std::numeric_limits<float>::infinity(), cost_.array() + 1.0f);
}

bool CostField::traversable(const Position& p) const {
  const auto i = geometry().indexOf(p);
  return i && !blocked_(i->row, i->column);
}

double CostField::costAt(const Position& p) const {
  const auto i = geometry().indexOf(p);
  if (!i || blocked_(i->row, i->column)) return kInf;
  return cost_(i->row, i->column);
}

template <typename F>
void CostField::visit(const Position& a, const Position& b, F&& f) const {
  const auto& g = geometry();
  const auto cell = [&](long x, long y) -> std::optional<mapping::Index> {
    if (x < 0 || y < 0 || x >= g.columns || y >= g.rows) return std::nullopt;
    return mapping::Index{static_cast<int>(y), static_cast<int>(x)};
  };
  const auto open = [&](long x, long y) {
    const auto i = cell(x, y);
    return i && !blocked_(i->row, i->column);
  };
  long px = 0, py = 0;
  bool first = true;
  detail::traverseCells(g, a, b, [&](long x, long y, double t0, double t1) {
    // Through a corner diagonally: both cells beside it must be open (a rover has a width).
    if (!first && x != px && y != py && !(open(px, y) && open(x, py)) && !f(std::nullopt, t0, t0))
      return false;
    first = false, px = x, py = y;
    return f(cell(x, y), t0, t1);
  });
}

template <typename F>
void CostField::walk(const Position& a, const Position& b, F&& f) const {
  // Exact: every cell the segment crosses with the length inside it (a corner touched, 0), so
  // the cost is the true line integral and no optimiser can slip between sample points.
  const double length = (b - a).norm();
  visit(a, b, [&](const std::optional<mapping::Index>& i, double t0, double t1) {
    f(i, (t1 - t0) * length);
    return true;
  });
}

double CostField::segmentCost(const Position& a, const Position& b) const {
  double cost = 0;
  walk(a, b, [&](const std::optional<mapping::Index>& i, double ds) {
    cost += (!i || blocked_(i->row, i->column)) ? kInf : (1.0 + cost_(i->row, i->column)) * ds;
  });
  return cost;
}

std::optional<double> CostField::firstBlockedFraction(const Position& a, const Position& b) const {
  // The same traversal as the cost: every cell whose interior the segment crosses is visited,
  // so no route can clip the corner of an obstacle between two samples, nor squeeze through
  // the point where two obstacles meet.
  std::optional<double> blocked_at;
  visit(a, b, [&](const std::optional<mapping::Index>& i, double t0, double) {
    if (i && !blocked_(i->row, i->column)) return true;
    blocked_at = t0;
    return false;
  });
  return blocked_at;
}

double CostField::routeCost(const std::vector<Position>& route) const {
  double cost = 0;
  for (std::size_t k = 1; k < route.size(); ++k) cost += segmentCost(route[k - 1], route[k]);
  return cost;
}

RouteStats CostField::evaluate(const std::vector<Position>& route) const {
  RouteStats st;
  st.class_mass.assign(snapshot_->classes(), 0.0);
  std::vector<float> p(snapshot_->classes());
  double unknown = 0;
  for (std::size_t k = 1; k < route.size(); ++k) {
    walk(route[k - 1], route[k], [&](const std::optional<mapping::Index>& i, double ds) {
      st.length_m += ds;
      if (!i || blocked_(i->row, i->column)) {
        st.crosses_obstacle = true;
        st.cost = kInf;
        return;
      }
      const double u = uncertainty_(i->row, i->column);
      st.cost += (1.0 + cost_(i->row, i->column)) * ds;
      st.expected_traversal_cost += expected_(i->row, i->column) * ds;
      st.max_uncertainty = std::max(st.max_uncertainty, u);
      st.mean_uncertainty += u * ds;
      if (unknown_(i->row, i->column)) unknown += ds;
      snapshot_->probabilities(*i, p.data());
      for (std::size_t c = 0; c < p.size(); ++c) st.class_mass[c] += p[c] * ds;
    });
  }
  if (st.length_m > 0) {
    st.mean_uncertainty /= st.length_m;
    st.unknown_fraction = unknown / st.length_m;
    for (auto& m : st.class_mass) m /= st.length_m;
  }
  return st;
}

}  // namespace regolith::planner
