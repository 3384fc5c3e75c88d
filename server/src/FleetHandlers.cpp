// WatchFleet: the rovers as they stream, from the FleetBoard the telemetry streams keep.
#include <chrono>
#include <map>
#include <thread>

#include "absl/strings/str_cat.h"
#include "regolith/server/TerrainAdvisorService.h"

namespace regolith::server {
namespace {

constexpr std::uint32_t kDefaultFleetIntervalMs = 1000;
constexpr std::uint32_t kMinFleetIntervalMs = 100;
constexpr std::uint32_t kDefaultTrackPoints = 64;

}  // namespace

grpc::Status TerrainAdvisorService::WatchFleet(grpc::ServerContext* context,
                                               const v1::WatchFleetRequest* request,
                                               grpc::ServerWriter<v1::FleetUpdate>* writer) {
  if (auto who = admit(*context, Rpc::kWatchFleet); !who.ok()) return toGrpc(who.status());
  if (request->track_points() > FleetBoard::kMaxTrackPoints) {
    return toGrpc(absl::InvalidArgumentError(absl::StrCat(
        "track_points: ", request->track_points(), " is over ", FleetBoard::kMaxTrackPoints)));
  }
  const std::size_t track_points =
      request->track_points() == 0 ? kDefaultTrackPoints : request->track_points();
  const auto interval = std::chrono::milliseconds(
      std::max(kMinFleetIntervalMs,
               request->interval_ms() == 0 ? kDefaultFleetIntervalMs : request->interval_ms()));
  std::uint64_t seen = 0;
  bool initial = true;
  // The last position number sent per rover (track_increments): bounded by the board's rovers
  // and pruned of the ones it has forgotten.
  std::map<std::string, std::uint64_t> sent;
  while (!context->IsCancelled() && !stopping_) {
    const auto started = std::chrono::steady_clock::now();
    if (initial || fleet_.revision() != seen) {
      v1::FleetUpdate update;
      update.set_initial(initial);
      for (auto& rover : fleet_.changedSince(seen, track_points,
                                             request->track_increments() ? &sent : nullptr, &seen))
        *update.add_rovers() = std::move(rover);
      const std::size_t known = fleet_.size();
      update.set_rovers_known(static_cast<std::uint32_t>(known));
      if (sent.size() > 2 * known + 16) sent.clear();       // forgotten rovers: start them afresh
      if (!writer->Write(update)) return grpc::Status::OK;  // the viewer went away
      initial = false;
    }
    while (!context->IsCancelled() && !stopping_ &&
           std::chrono::steady_clock::now() - started < interval) {
      std::this_thread::sleep_for(std::chrono::milliseconds(50));
    }
  }
  if (stopping_) return grpc::Status(grpc::StatusCode::UNAVAILABLE, "the server is shutting down");
  return grpc::Status::OK;
}

}  // namespace regolith::server
