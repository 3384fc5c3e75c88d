#include "PlanningCache.h"

namespace regolith::server {

absl::StatusOr<std::shared_ptr<const planner::CostField>> PlanningCache::costField(
    const MapVersion& map, const std::shared_ptr<const mapping::MapSnapshot>& snapshot,
    const planner::CostOptions& cost) {
  const FieldKey key{map, Pricing(cost)};
  {
    std::lock_guard lock(fields_mutex_);
    if (auto it = fields_.find(key); it != fields_.end()) return it->second;
  }
  auto built = planner::CostField::build(snapshot, cost);
  if (!built.ok()) return built.status();
  auto field = std::make_shared<const planner::CostField>(std::move(*built));
  std::lock_guard lock(fields_mutex_);
  // Fields of another version of this map will not be asked for again.
  for (auto it = fields_.begin(); it != fields_.end();) {
    const MapVersion& held = it->first.first;
    const bool stale = held.snapshot == map.snapshot && held.version != map.version;
    it = stale ? fields_.erase(it) : std::next(it);
  }
  if (fields_.size() >= kMaxFields) fields_.erase(fields_.begin());
  fields_.emplace(key, field);
  return field;
}

std::shared_ptr<planner::RoadmapPlanner> PlanningCache::roadmap(
    const MapVersion& map, const planner::CostOptions& cost, planner::PlannerKind kind,
    std::shared_ptr<const planner::CostField> field) {
  const RoadmapKey key{map, Pricing(cost), static_cast<int>(kind)};
  std::lock_guard lock(roadmaps_mutex_);
  for (auto it = roadmaps_.begin(); it != roadmaps_.end();) {
    it = std::get<0>(it->first) == map ? std::next(it) : roadmaps_.erase(it);
  }
  auto& slot = roadmaps_[key];
  if (!slot) slot = std::make_shared<planner::RoadmapPlanner>(std::move(field), kind);
  return slot;
}

}  // namespace regolith::server
