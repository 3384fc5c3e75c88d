#pragma once
// One browser's live view: a WatchMap and a WatchFleet on the server, each on its own thread,
// turned into NDJSON lines for /api/live. Bounded: when the browser reads slower than the map
// changes and kMaxQueuedLines pile up, the feed ends with an "overflow" error line (the page
// reconnects and starts again from a full initial update) instead of growing.

#include <condition_variable>
#include <deque>
#include <memory>
#include <mutex>
#include <optional>
#include <string>
#include <thread>

#include "regolith/clients/RegolithClient.h"

namespace regolith::view {

class LiveFeed {
 public:
  static constexpr std::size_t kMaxQueuedLines = 256;
  // The layers the page draws, per watched tile (and for a saved snapshot's map).
  static constexpr v1::MapLayer kLayers[] = {
      v1::MAP_LAYER_ARGMAX_CLASS, v1::MAP_LAYER_ENTROPY,           v1::MAP_LAYER_COST,
      v1::MAP_LAYER_EPISTEMIC,    v1::MAP_LAYER_OBSERVATION_COUNT, v1::MAP_LAYER_NOVELTY};

  LiveFeed(std::shared_ptr<clients::RegolithClient> client, int interval_ms);
  ~LiveFeed();  // cancels both watches and joins their threads

  // The next line, waiting at most `wait`: "" on timeout (send a heartbeat), nullopt once the
  // feed has ended and every line is out.
  std::optional<std::string> next(std::chrono::milliseconds wait);
  void stop();

 private:
  void push(std::string line);
  void end(const absl::Status& status);

  std::shared_ptr<clients::RegolithClient> client_;
  clients::WatchControl map_control_, fleet_control_;
  std::mutex mutex_;
  std::condition_variable ready_;
  std::deque<std::string> lines_;
  bool ended_ = false;
  std::thread map_thread_, fleet_thread_;
};

}  // namespace regolith::view
