// PlanPath and PlanRoutes: a request's pricing and budget, the cached cost field, one of the
// planners, the route back in the API's shape.
#include <algorithm>
#include <chrono>

#include "PlanningCache.h"
#include "absl/strings/str_cat.h"
#include "regolith/api/Conversions.h"
#include "regolith/planner/RoutePlanner.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace regolith::server {

grpc::Status TerrainAdvisorService::PlanPath(grpc::ServerContext* context,
                                             const v1::PlanPathRequest* request,
                                             v1::PlanPathResponse* response) {
  if (auto who = admit(*context, Rpc::kPlanPath); !who.ok()) return toGrpc(who.status());
  auto source = mapFor(request->snapshot());
  if (!source.ok()) return toGrpc(source.status());
  return planOn(context, *request, *source, 1.0, response);
}

grpc::Status TerrainAdvisorService::PlanRoutes(grpc::ServerContext* context,
                                               const v1::PlanRoutesRequest* request,
                                               v1::PlanRoutesResponse* response) {
  if (auto who = admit(*context, Rpc::kPlanRoutes); !who.ok()) return toGrpc(who.status());
  const int n = request->risk_weights_size();
  if (n < 1 || n > 16) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("risk_weights: 1 to 16 values, got ", n));
  }
  const double per_route = request->base().time_budget_s() > 0 ? request->base().time_budget_s()
                                                               : options_.default_plan_seconds;
  if (n * per_route > options_.max_plan_seconds) {
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat(n, " routes x ", per_route, " s is over this server's limit of ",
                     options_.max_plan_seconds, " s of planning per request"));
  }
  auto source = mapFor(request->base().snapshot());  // one version for every route
  if (!source.ok()) return toGrpc(source.status());
  for (int i = 0; i < n; ++i) {
    v1::PlanPathRequest one = request->base();
    one.set_risk_weight(request->risk_weights(i));
    auto* route = response->add_routes();
    // The routes still to plan share the time left before the deadline equally.
    const auto s = planOn(context, one, *source, 1.0 / (n - i), route);
    if (!s.ok()) {
      return grpc::Status(s.error_code(),
                          absl::StrCat("risk_weights[", i, "]: ", s.error_message()));
    }
  }
  return grpc::Status::OK;
}

grpc::Status TerrainAdvisorService::planOn(
    grpc::ServerContext* context, const v1::PlanPathRequest& req,
    const std::shared_ptr<const mapping::MapSnapshot>& snapshot, double share,
    v1::PlanPathResponse* response) {
  const auto started = std::chrono::steady_clock::now();
  const v1::PlanPathRequest* request = &req;
  auto kind = api::plannerOf(request->planner());
  if (!kind.ok()) return toGrpc(kind.status());
  if (!(request->time_budget_s() >= 0)) {
    return grpc::Status(grpc::StatusCode::INVALID_ARGUMENT,
                        absl::StrCat("time_budget_s must be > 0, got ", request->time_budget_s()));
  }
  if (request->time_budget_s() > options_.max_plan_seconds) {
    return grpc::Status(
        grpc::StatusCode::RESOURCE_EXHAUSTED,
        absl::StrCat("time_budget_s: ", request->time_budget_s(),
                     " s is over this server's limit of ", options_.max_plan_seconds, " s"));
  }
  auto pricing = api::costOptionsOf(*request);
  if (!pricing.ok()) return toGrpc(pricing.status());
  const planner::CostOptions& cost = *pricing;
  const MapVersion map{request->snapshot(), snapshot->version()};
  auto field = planning_->costField(map, snapshot, cost);
  if (!field.ok()) return toGrpc(field.status());

  planner::PlanRequest plan;
  plan.start = {request->start().x_m(), request->start().y_m()};
  plan.goal = {request->goal().x_m(), request->goal().y_m()};
  plan.planner = *kind;
  plan.time_budget_s =
      request->time_budget_s() > 0 ? request->time_budget_s() : options_.default_plan_seconds;
  // The budget covers the whole call: building the cost field (on a cache miss) spent part of
  // it. When that took nearly all, the planner still gets a twentieth, so a first query on a
  // large map answers a little late rather than not at all.
  const double spent =
      std::chrono::duration<double>(std::chrono::steady_clock::now() - started).count();
  plan.time_budget_s = std::max(plan.time_budget_s - spent, 0.05 * plan.time_budget_s);
  // The client's deadline caps the budget, leaving a little time to answer.
  const auto remaining =
      std::chrono::duration<double>(context->deadline() - std::chrono::system_clock::now()).count();
  if (remaining * share < plan.time_budget_s) plan.time_budget_s = remaining * share * 0.9;
  if (plan.time_budget_s <= 0) {
    return grpc::Status(
        grpc::StatusCode::DEADLINE_EXCEEDED,
        absl::StrCat(planner::plannerName(*kind), ": the request deadline leaves no time to plan"));
  }
  plan.cancelled = [context] { return context->IsCancelled(); };
  auto route = planner::RoadmapPlanner::supports(*kind)
                   ? planning_->roadmap(map, cost, *kind, *field)->plan(plan)
                   : planner::planRoute(**field, plan);
  if (!route.ok()) return toGrpc(route.status());

  api::routeToProto(*route, snapshot->frame(), snapshot->version(), response);
  metrics_.planned();
  return grpc::Status::OK;
}

}  // namespace regolith::server
