#include "LiveFeed.h"

#include "JsonBridge.h"
#include "absl/strings/str_cat.h"

namespace regolith::view {

LiveFeed::LiveFeed(std::shared_ptr<clients::RegolithClient> client, int interval_ms)
    : client_(std::move(client)) {
  v1::WatchMapRequest map_request;
  for (auto layer : kLayers) map_request.add_layers(layer);
  map_request.set_tile_size_cells(64);
  map_request.set_interval_ms(static_cast<std::uint32_t>(interval_ms));
  v1::WatchFleetRequest fleet_request;
  fleet_request.set_interval_ms(static_cast<std::uint32_t>(std::max(100, interval_ms)));
  fleet_request.set_track_points(256);
  fleet_request.set_track_increments(true);  // the page appends: each position crosses once

  map_thread_ = std::thread([this, map_request] {
    end(client_->watchMap(
        map_request,
        [this](const v1::MapUpdate& update) {
          push(mapUpdateJson(update));
          return true;
        },
        0, &map_control_));
  });
  fleet_thread_ = std::thread([this, fleet_request] {
    end(client_->watchFleet(
        fleet_request,
        [this](const v1::FleetUpdate& update) {
          push(fleetUpdateJson(update));
          return true;
        },
        0, &fleet_control_));
  });
}

LiveFeed::~LiveFeed() {
  stop();
  map_thread_.join();
  fleet_thread_.join();
}

void LiveFeed::stop() {
  {
    std::lock_guard lock(mutex_);
    ended_ = true;
  }
  map_control_.cancel();
  fleet_control_.cancel();
  ready_.notify_all();
}

void LiveFeed::push(std::string line) {
  std::unique_lock lock(mutex_);
  if (ended_) return;
  if (lines_.size() >= kMaxQueuedLines) {
    lock.unlock();
    end(absl::ResourceExhaustedError(absl::StrCat(
        "overflow: the browser fell ", kMaxQueuedLines, " updates behind; reconnect")));
    return;
  }
  lines_.push_back(std::move(line));
  ready_.notify_one();
}

void LiveFeed::end(const absl::Status& status) {
  {
    std::lock_guard lock(mutex_);
    if (ended_) return;
    ended_ = true;
    // A watch that ends by itself (the server stops) is news for the page as well.
    const absl::Status why =
        status.ok() ? absl::UnavailableError("the server ended the watch") : status;
    lines_.push_back(absl::StrCat(R"({"type":"error","error":)", errorJson(why), "}"));
  }
  map_control_.cancel();
  fleet_control_.cancel();
  ready_.notify_all();
}

std::optional<std::string> LiveFeed::next(std::chrono::milliseconds wait) {
  std::unique_lock lock(mutex_);
  ready_.wait_for(lock, wait, [this] { return !lines_.empty() || ended_; });
  if (!lines_.empty()) {
    std::string line = std::move(lines_.front());
    lines_.pop_front();
    return line;
  }
  if (ended_) return std::nullopt;
  return std::string();
}

}  // namespace regolith::view
