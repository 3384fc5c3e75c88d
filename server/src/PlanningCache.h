#pragma once
// Cost fields and roadmaps kept between planning queries: building a 4096^2 field takes ~0.3 s
// and a PRM* roadmap longer, so each is built on the first query for a map version and a
// pricing, and reused until that map moves on to another version.

#include <map>
#include <memory>
#include <mutex>
#include <string>
#include <tuple>

#include "absl/status/statusor.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/planner/CostField.h"
#include "regolith/planner/RoutePlanner.h"

namespace regolith::server {

// One version of one map: the snapshot's name (empty: the live map) and its version.
struct MapVersion {
  std::string snapshot;
  std::uint64_t version = 0;

  bool operator<(const MapVersion& o) const {
    return std::tie(snapshot, version) < std::tie(o.snapshot, o.version);
  }
  bool operator==(const MapVersion& o) const {
    return snapshot == o.snapshot && version == o.version;
  }
};

class PlanningCache {
 public:
  // The cost field of `snapshot` (named by `map`) under `cost`. Fields of other versions of
  // the same map are dropped; at most kMaxFields are kept. Built outside the lock, so other
  // queries go on meanwhile (two may build the same one).
  absl::StatusOr<std::shared_ptr<const planner::CostField>> costField(
      const MapVersion& map, const std::shared_ptr<const mapping::MapSnapshot>& snapshot,
      const planner::CostOptions& cost);
  // The PRM*-family roadmap over `field` for this map version, pricing and planner; roadmaps
  // of every other map version are dropped (a plan never mixes versions).
  std::shared_ptr<planner::RoadmapPlanner> roadmap(const MapVersion& map,
                                                   const planner::CostOptions& cost,
                                                   planner::PlannerKind kind,
                                                   std::shared_ptr<const planner::CostField> field);

  static constexpr std::size_t kMaxFields = 8;

 private:
  // Every pricing field, compared exactly (two risk weights that print alike are different).
  struct Pricing {
    double risk_weight, cvar_alpha, novelty_share;
    int unknown_cells, novel_cells;
    explicit Pricing(const planner::CostOptions& c)
        : risk_weight(c.risk_weight),
          cvar_alpha(c.cvar_alpha),
          novelty_share(c.novelty_share),
          unknown_cells(static_cast<int>(c.unknown_cells)),
          novel_cells(static_cast<int>(c.novel_cells)) {}
    auto tie() const {
      return std::tie(risk_weight, cvar_alpha, novelty_share, unknown_cells, novel_cells);
    }
    bool operator<(const Pricing& o) const { return tie() < o.tie(); }
  };
  using FieldKey = std::pair<MapVersion, Pricing>;
  using RoadmapKey = std::tuple<MapVersion, Pricing, int>;

  std::mutex fields_mutex_;
  std::map<FieldKey, std::shared_ptr<const planner::CostField>> fields_;
  std::mutex roadmaps_mutex_;
  std::map<RoadmapKey, std::shared_ptr<planner::RoadmapPlanner>> roadmaps_;
};

}  // namespace regolith::server
