#include "regolith/server/FleetBoard.h"

#include <algorithm>
#include <chrono>

namespace regolith::server {

FleetBoard::FleetBoard(std::size_t max_rovers, std::size_t track_points)
    : max_rovers_(std::max<std::size_t>(1, max_rovers)),
      track_points_(std::clamp<std::size_t>(track_points, 1, kMaxTrackPoints)) {}

FleetBoard::Rover& FleetBoard::touch(const std::string& rover_id) {
  Rover& rover = rovers_[rover_id];
  rover.revision = ++revision_;
  return rover;
}

void FleetBoard::forgetBeyondLimit() {
  while (rovers_.size() > max_rovers_) {
    // The silent rover changed longest ago; streaming ones stay (the server caps streams).
    auto oldest = rovers_.end();
    for (auto it = rovers_.begin(); it != rovers_.end(); ++it) {
      if (it->second.open_streams > 0) continue;
      if (oldest == rovers_.end() || it->second.revision < oldest->second.revision) oldest = it;
    }
    if (oldest == rovers_.end()) return;
    rovers_.erase(oldest);
  }
}

void FleetBoard::streamOpened(const std::string& rover_id) {
  std::lock_guard lock(mutex_);
  ++touch(rover_id).open_streams;
  forgetBeyondLimit();
}

void FleetBoard::streamClosed(const std::string& rover_id) {
  std::lock_guard lock(mutex_);
  auto it = rovers_.find(rover_id);
  if (it == rovers_.end()) return;
  it->second.open_streams = std::max(0, it->second.open_streams - 1);
  it->second.revision = ++revision_;
  forgetBeyondLimit();
}

void FleetBoard::record(const v1::TerrainEstimate& estimate) {
  const auto now_ms = std::chrono::duration_cast<std::chrono::milliseconds>(
                          std::chrono::system_clock::now().time_since_epoch())
                          .count();
  std::lock_guard lock(mutex_);
  Rover& rover = touch(estimate.rover_id());
  rover.latest = estimate;
  rover.has_estimate = true;
  ++rover.windows;
  rover.updated_unix_ms = now_ms;
  if (estimate.has_position()) {
    ++rover.positions;
    rover.track.push_back(estimate.position());
    if (rover.track.size() > track_points_) rover.track.pop_front();
  }
  forgetBeyondLimit();
}

std::uint64_t FleetBoard::revision() const {
  std::lock_guard lock(mutex_);
  return revision_;
}

std::size_t FleetBoard::size() const {
  std::lock_guard lock(mutex_);
  return rovers_.size();
}

std::vector<v1::RoverState> FleetBoard::changedSince(std::uint64_t revision,
                                                     std::size_t track_points,
                                                     std::map<std::string, std::uint64_t>* sent,
                                                     std::uint64_t* now) const {
  std::lock_guard lock(mutex_);
  if (now) *now = revision_;
  std::vector<v1::RoverState> out;
  for (const auto& [id, rover] : rovers_) {
    if (rover.revision <= revision) continue;
    v1::RoverState& state = out.emplace_back();
    state.set_rover_id(id);
    state.set_streaming(rover.open_streams > 0);
    if (rover.has_estimate) *state.mutable_latest() = rover.latest;
    std::size_t n = std::min(track_points, rover.track.size());
    if (sent) {  // only what this watcher has not had
      auto& had = (*sent)[id];
      if (had <= rover.positions) n = std::min<std::size_t>(n, rover.positions - had);
      had = rover.positions;
    }
    state.set_track_first_window(rover.positions - n + 1);
    for (auto it = rover.track.end() - static_cast<std::ptrdiff_t>(n); it != rover.track.end();
         ++it)
      *state.add_track() = *it;
    state.set_windows(rover.windows);
    state.set_updated_unix_ms(rover.updated_unix_ms);
  }
  return out;
}

}  // namespace regolith::server
