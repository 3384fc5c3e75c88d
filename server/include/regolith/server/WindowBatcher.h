#pragma once
// Classifies the windows of every stream in shared batches and fuses them into the map.
//
// Streams queue the windows they cut; inference threads take whatever is queued (up to
// `max_batch_windows`, same model) and run it as one forward pass of count x M passes, then
// hand the whole batch to the fuse function at once (one store transaction for all of it).
// Batching costs no waiting: a thread starts as soon as one window is queued, and windows that
// arrive while it works form the next batch.
//
// Backpressure: the queue admits windows while it holds fewer than `max_queued_windows`; a
// stream that finds it full stops reading its client's telemetry (gRPC flow control then slows
// that client down) until waitForRoom() calls back. No window is ever dropped. Memory stays bounded
// by the queue (plus at most one chunk's windows per stream), the streams' window buffers and
// gRPC's message limit.

#include <chrono>
#include <condition_variable>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/mapping/DurableMap.h"
#include "regolith/server/ModelRegistry.h"
#include "regolith/server/ServiceMetrics.h"

namespace regolith::server {

// A window a stream has cut and wants classified (and fused, when it has a track).
struct ReadyWindow {
  std::shared_ptr<const ActiveModel> model;  // the model active when the window was cut
  std::vector<float> raw;                    // [channels, window_samples], not normalised
  std::string rover_id;
  mapping::TerrainObservation observation;  // track and end time; the batcher adds the rest
  std::chrono::steady_clock::time_point ready_at = std::chrono::steady_clock::now();
};

struct ClassifiedWindow {
  std::vector<float> probabilities;  // mean over the passes, K classes
  float predictive_entropy = 0, expected_entropy = 0, mutual_information = 0;  // [nats]
  int mc_samples = 1;
  float novelty_score = 0;  // NoveltyModel::score; 0 for models without one
  bool novel = false;       // classifier::isNovel(novelty_score)
  int fused_cells = 0;
  std::shared_ptr<const ActiveModel> model;
  std::chrono::steady_clock::time_point ready_at;  // when the stream cut the window
};

struct BatcherOptions {
  int threads = 1;                // inference threads (each call single-threaded)
  int max_batch_windows = 64;     // windows per forward pass at most
  int max_queued_windows = 4096;  // windows waiting for inference, over all streams
};

class WindowBatcher {
 public:
  // Each classified batch with tracks is stored and fused into `map` in one call
  // (DurableMap::fuseBatch: one store transaction for all of it).
  WindowBatcher(BatcherOptions options, std::shared_ptr<mapping::DurableMap> map,
                ServiceMetrics* metrics);
  // Finishes every queued window, then stops the threads.
  ~WindowBatcher();
  WindowBatcher(const WindowBatcher&) = delete;
  WindowBatcher& operator=(const WindowBatcher&) = delete;

  using Completion = std::function<void(absl::StatusOr<ClassifiedWindow>)>;
  // Queues a window without waiting; `done` runs on an inference thread once it is classified
  // and fused. Callers check hasRoom() first (see Backpressure above).
  void enqueue(ReadyWindow window, Completion done);
  // While the queue is full: keeps `ready` and calls it once, on an inference thread, as soon as
  // there is room (or when the batcher stops), and returns true. With room now: returns false
  // and never calls it (so a caller may hold its own lock).
  bool waitForRoom(std::function<void()> ready);

  std::size_t queued() const;
  const BatcherOptions& options() const { return options_; }

 private:
  struct Job {
    ReadyWindow window;
    Completion done;
  };
  void run();
  void process(std::vector<Job>& batch);

  BatcherOptions options_;
  std::shared_ptr<mapping::DurableMap> map_;
  ServiceMetrics* metrics_;
  mutable std::mutex mutex_;
  std::condition_variable work_;
  std::deque<Job> queue_;
  std::vector<std::function<void()>> room_waiters_;
  bool stopping_ = false;
  std::vector<std::thread> threads_;
};

}  // namespace regolith::server
