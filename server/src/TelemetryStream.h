#pragma once
// StreamTelemetry as a gRPC callback reactor: no thread per stream. Reads, inference and writes
// overlap: the next chunk is read while the last one's windows are classified, and estimates go
// out in window order as they complete.
//
// Flow control, per stream: at most kMaxPendingEstimates estimates cut but not yet written;
// beyond that (a client that does not read its estimates) the stream stops reading until its
// writes drain, so a slow consumer holds back only itself. Globally: the WindowBatcher's bounded
// queue (see WindowBatcher.h).
//
// Bytes in flight per stream: one chunk (at most --max-message-bytes), the session's window
// buffer and poses, and at most kMaxPendingEstimates + StreamLimits::max_windows_per_chunk
// windows. The reactor reads raw bytes and parses them itself, so a truncated or garbage
// message ends the stream with INVALID_ARGUMENT instead of looking like a half-close.

#include <grpcpp/grpcpp.h>

#include <deque>
#include <memory>
#include <mutex>

#include "regolith/server/Auth.h"
#include "regolith/server/EventLog.h"
#include "regolith/server/FleetBoard.h"
#include "regolith/server/ModelRegistry.h"
#include "regolith/server/ServiceMetrics.h"
#include "regolith/server/TelemetrySession.h"
#include "regolith/server/WindowBatcher.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::server {

struct StreamDependencies {
  ModelRegistry* models;
  WindowBatcher* batcher;
  ServiceMetrics* metrics;
  EventLog* log;  // may be null
  FleetBoard* fleet;  // sees the stream open and close and every estimate it sends
  std::string map_frame;
  Principal* principal;  // null without authentication; its open_streams counts this stream
  StreamLimits limits;
  FootprintModel footprint;
};

class TelemetryStream final : public grpc::ServerBidiReactor<grpc::ByteBuffer, grpc::ByteBuffer> {
 public:
  static constexpr std::size_t kMaxPendingEstimates = 64;

  // Deletes itself once gRPC is done with it and no window of it is still being classified.
  TelemetryStream(grpc::CallbackServerContext* context, StreamDependencies deps);

  void OnReadDone(bool ok) override;
  void OnWriteDone(bool ok) override;
  void OnCancel() override;
  void OnDone() override;

 private:
  struct Pending {
    v1::TerrainEstimate estimate;
    bool ready = false;
    std::chrono::steady_clock::time_point cut_at;
  };
  using Lock = std::unique_lock<std::mutex>;

  void onClassified(Pending* pending, absl::StatusOr<ClassifiedWindow> result);
  void onRoom();
  // Each of these expects the lock held.
  void pumpWrites();
  void maybeRead();
  void maybeFinish();
  void fail(absl::Status status);
  // Unlocks; deletes this when nothing refers to it any more.
  void releaseIfDone(Lock& lock);

  grpc::CallbackServerContext* context_;
  StreamDependencies deps_;
  std::mutex mutex_;
  TelemetrySession session_;
  grpc::ByteBuffer read_buffer_, write_buffer_;
  v1::TelemetryChunk chunk_;
  std::uint64_t chunks_read_ = 0;
  std::deque<Pending> pending_;  // stable addresses on push_back / pop_front
  std::size_t in_flight_ = 0;    // windows in the batcher
  bool reading_ = false, writing_ = false, reads_done_ = false;
  bool waiting_for_room_ = false, finished_ = false, done_ = false;
  absl::Status error_;
  std::uint64_t windows_written_ = 0;
  bool on_fleet_board_ = false;  // told the FleetBoard this rover streams
  std::chrono::steady_clock::time_point opened_ = std::chrono::steady_clock::now();
};

}  // namespace regolith::server
