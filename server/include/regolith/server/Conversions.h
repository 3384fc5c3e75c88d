#pragma once
// Conversions between the core types and the v1 API, shared by the service and the CLI's
// offline tools so both answer in the same shape.

#include <cstdint>

#include "regolith/mapping/GeoFrame.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::server {

// Waypoints (map metres and geographic), the route report, planner and map version.
void routeToProto(const planner::Route& route, const mapping::GeoFrame& frame,
                  std::uint64_t map_version, v1::PlanPathResponse* response);

}  // namespace regolith::server
