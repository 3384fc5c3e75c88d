#pragma once
// Traversal cost over an immutable map snapshot. Per metre, a cell costs
//   1 + expected_cost + lambda * U   (or CVaR_alpha of the cell's cost instead of its mean),
// expected_cost = sum_k p_k cost_k from the class catalogue, U = H(p) / log K the cell's
// normalised predictive entropy in [0, 1] (1 for a never-observed cell, whose expected cost is
// the catalogue's mean: the prior). A route costs the integral of that along its length,
// evaluated the same way for every planner, so figures compare.
// Obstacles: cells whose most probable class is lethal, cells outside the map and, under the
// FORBIDDEN policy, never-observed cells.
// Novel ground: a cell whose fused evidence came mostly (novelty share >= novelty_share) from
// windows the classifier flagged as unlike its training terrain is, by default, priced as if
// never observed (catalogue mean cost, U = 1, an obstacle under FORBIDDEN): the class the
// model gave it is a guess about terrain it does not know, so its cost is not trusted either.

#include <memory>
#include <optional>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/mapping/MapSnapshot.h"

namespace regolith::planner {

using mapping::Position;

enum class UnknownCellPolicy { kPrior, kForbidden };
// How cells of novel terrain are priced: as never-observed ground, or from their evidence.
enum class NovelCellPolicy { kAsUnknown, kTrust };

// The policies' names on command lines and in export metadata: "prior" / "forbidden",
// "unknown" / "trust"; nullopt for any other name.
const char* policyName(UnknownCellPolicy policy);
const char* policyName(NovelCellPolicy policy);
std::optional<UnknownCellPolicy> unknownCellPolicyFromName(std::string_view name);
std::optional<NovelCellPolicy> novelCellPolicyFromName(std::string_view name);

struct CostOptions {
  double risk_weight = 0;  // lambda >= 0
  UnknownCellPolicy unknown_cells = UnknownCellPolicy::kPrior;
  // In (0, 1]: price a cell by the CVaR at this level of its cost distribution (the mean cost
  // of its worst `cvar_alpha` probability mass over the classes) instead of the mean; 0: mean.
  double cvar_alpha = 0;
  NovelCellPolicy novel_cells = NovelCellPolicy::kAsUnknown;
  double novelty_share = 0.5;  // in (0, 1]: the novelty layer's value from which a cell is novel
};

// CVaR_alpha of a categorical cost distribution: the mean over the worst alpha of the mass.
double conditionalValueAtRisk(const std::vector<double>& probabilities,
                              const std::vector<double>& costs, double alpha);

// Length-weighted figures of a route over a cost field.
struct RouteStats {
  double length_m = 0;
  double cost = 0;                     // integral of (1 + cost) ds
  double expected_traversal_cost = 0;  // integral of the catalogue cost alone ds
  double max_uncertainty = 0;
  double mean_uncertainty = 0;
  double unknown_fraction = 0;     // of the length over cells priced as unknown (unseen or novel)
  std::vector<double> class_mass;  // length-weighted mean probability per class
  bool crosses_obstacle = false;
};

class CostField {
 public:
  // InvalidArgument for a negative or non-finite risk weight.
  static absl::StatusOr<CostField> build(std::shared_ptr<const mapping::MapSnapshot> snapshot,
                                         const CostOptions& options);

  const mapping::GridGeometry& geometry() const { return snapshot_->geometry(); }
  const mapping::MapSnapshot& snapshot() const { return *snapshot_; }
  const CostOptions& options() const { return options_; }

  bool traversable(const Position& p) const;
  bool traversable(const mapping::Index& i) const { return !blocked_(i.row, i.column); }
  // Cost per metre on top of the base 1 (infinite for an obstacle).
  double costAt(const Position& p) const;
  double cellCost(const mapping::Index& i) const { return cost_(i.row, i.column); }
  // What the planner integrates, per cell [per metre]: 1 + cost, +inf on obstacles. The layer
  // a rehearsal export carries, and what an independent reference plans on.
  mapping::Layer costPerMetre() const;
  // The cheapest traversable cell's 1 + cost [per metre], >= 1: no route costs less than this
  // times its length, the lower bound behind every heuristic and informed set.
  double minCostPerMetre() const { return min_cost_per_m_; }

  // Integral of (1 + cost) ds along the straight segment a -> b, exactly: the length inside
  // every cell it crosses (grid traversal); infinite when the segment touches an obstacle.
  double segmentCost(const Position& a, const Position& b) const;
  double routeCost(const std::vector<Position>& route) const;
  // Where a -> b first enters an obstacle or leaves the map, as a fraction of its length in
  // [0, 1), by exact grid traversal (every cell the segment's interior crosses); nullopt when
  // the segment is clear.
  std::optional<double> firstBlockedFraction(const Position& a, const Position& b) const;
  RouteStats evaluate(const std::vector<Position>& route) const;

 private:
  CostField(std::shared_ptr<const mapping::MapSnapshot> snapshot, CostOptions options);
  // Calls f(cell, t0, t1) for every cell the segment a -> b crosses, in order, [t0, t1] the
  // part inside it as fractions of the segment; nullopt (with t1 = t0) off the map and where
  // the segment passes diagonally through a corner beside an obstacle, squeezing between two
  // cells that touch only there. Stops when f returns false.
  template <typename F>
  void visit(const Position& a, const Position& b, F&& f) const;
  // visit() with the length [m] inside each cell instead of the fractions, to the end.
  template <typename F>
  void walk(const Position& a, const Position& b, F&& f) const;

  std::shared_ptr<const mapping::MapSnapshot> snapshot_;
  CostOptions options_;
  mapping::Layer cost_;         // per-metre cost on top of 1 (expected + lambda U)
  mapping::Layer expected_;     // catalogue cost alone
  mapping::Layer uncertainty_;  // U in [0, 1]
  Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic> blocked_;
  Eigen::Matrix<bool, Eigen::Dynamic, Eigen::Dynamic> unknown_;  // priced as never observed
  double min_cost_per_m_ = 1.0;
};

}  // namespace regolith::planner
