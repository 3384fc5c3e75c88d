#pragma once
// What the server knows of each rover, for WatchFleet: its latest estimate, the mean positions
// of its latest windows (map frame, metres) and whether it streams now. Bounded by design: at
// most `max_rovers` rovers (the oldest silent ones are forgotten first) and `track_points`
// positions each, so a client that invents rover ids cannot grow it. Thread-safe; recording an
// estimate costs one short lock and a copy of the estimate.

#include <cstdint>
#include <deque>
#include <map>
#include <mutex>
#include <string>
#include <vector>

#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::server {

class FleetBoard {
 public:
  static constexpr std::size_t kMaxTrackPoints = 1024;

  explicit FleetBoard(std::size_t max_rovers = 4096, std::size_t track_points = kMaxTrackPoints);

  void streamOpened(const std::string& rover_id);
  void streamClosed(const std::string& rover_id);
  // An estimate sent to its rover; one without a position (no pose) keeps the track as it is.
  void record(const v1::TerrainEstimate& estimate);

  // A counter that grows with every change; `changedSince(c)` lists the rovers changed after
  // the board's counter was `c` (0: every rover), each with its last `track_points` positions.
  // With `sent` (rover -> the last position number a watcher has), only newer positions go
  // out, and `sent` is brought up to date. `now` (optional) receives the revision the list is
  // complete up to: the next call's `revision`.
  std::uint64_t revision() const;
  std::vector<v1::RoverState> changedSince(std::uint64_t revision, std::size_t track_points,
                                           std::map<std::string, std::uint64_t>* sent = nullptr,
                                           std::uint64_t* now = nullptr) const;
  std::size_t size() const;

 private:
  struct Rover {
    v1::TerrainEstimate latest;
    bool has_estimate = false;
    int open_streams = 0;
    std::deque<v1::MapPosition> track;
    std::uint64_t positions = 0;  // estimates with a position so far: the newest's number
    std::uint64_t windows = 0;
    std::int64_t updated_unix_ms = 0;
    std::uint64_t revision = 0;  // the board's revision at this rover's last change
  };
  Rover& touch(const std::string& rover_id);  // with mutex_ held
  void forgetBeyondLimit();                   // with mutex_ held

  const std::size_t max_rovers_, track_points_;
  mutable std::mutex mutex_;
  std::map<std::string, Rover> rovers_;
  std::uint64_t revision_ = 0;
};

}  // namespace regolith::server
