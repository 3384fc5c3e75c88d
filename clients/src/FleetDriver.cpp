#include "FleetDriver.h"

#include <algorithm>
#include <condition_variable>
#include <mutex>
#include <queue>
#include <thread>

#include "absl/strings/str_cat.h"

namespace regolith::clients {
namespace {

using Clock = std::chrono::steady_clock;

// One rover's stream. release() (pacing thread) makes chunks due; writes go out one at a time,
// the next as soon as the previous completes, so chunks queue here rather than in gRPC.
class RoverStream final : public grpc::ClientBidiReactor<v1::TelemetryChunk, v1::TerrainEstimate> {
 public:
  RoverStream(RegolithClient& client, const FleetSchedule& schedule, std::string rover_id)
      : schedule_(schedule), sent_(schedule.chunks->size()) {
    first_ = schedule.chunks->front();
    first_.set_rover_id(std::move(rover_id));
    client.authorize(context_);
    client.stub().async()->StreamTelemetry(&context_, this);
    StartRead(&estimate_);
    StartCall();
  }

  // Chunks [0, due) may leave now.
  void release(std::size_t due) {
    std::lock_guard lock(mutex_);
    released_ = std::max(released_, due);
    if (!writing_) writeNextLocked();
  }

  void OnWriteDone(bool ok) override {
    std::lock_guard lock(mutex_);
    writing_ = false;
    if (!ok) return;  // the stream is ending: OnDone reports why
    ++written_;
    writeNextLocked();
  }

  void OnReadDone(bool ok) override {
    if (!ok) return;
    record(estimate_);
    StartRead(&estimate_);
  }

  void OnDone(const grpc::Status& status) override {
    {
      std::lock_guard lock(mutex_);
      outcome_.status = fromGrpc(status);
      done_ = true;
    }
    finished_.notify_all();
  }

  RoverOutcome wait() {
    std::unique_lock lock(mutex_);
    finished_.wait(lock, [&] { return done_; });
    return std::move(outcome_);
  }

 private:
  void writeNextLocked() {
    const auto& chunks = *schedule_.chunks;
    if (written_ < released_ && written_ < chunks.size()) {
      writing_ = true;
      sent_[written_] = Clock::now();
      sent_count_ = written_ + 1;
      StartWrite(written_ == 0 ? &first_ : &chunks[written_]);
    } else if (written_ == chunks.size() && !writes_done_) {
      writes_done_ = true;
      StartWritesDone();
    }
  }

  // Reads run one at a time (each starts the next), so no lock for the outcome's counters;
  // the send times are read under the lock they are written under.
  void record(const v1::TerrainEstimate& e) {
    const auto now = Clock::now();
    const auto& last_ns = *schedule_.last_ns;
    // The chunk that completed the window: the first whose last sample is at or after its end.
    const auto it = std::lower_bound(last_ns.begin(), last_ns.end(), e.span().end_ns());
    const std::size_t chunk = std::min<std::size_t>(it - last_ns.begin(), last_ns.size() - 1);
    {
      std::lock_guard lock(mutex_);
      if (chunk < sent_count_) {
        outcome_.latencies_ms.push_back(
            std::chrono::duration<double, std::milli>(now - sent_[chunk]).count());
      }
    }
    if (e.window_index() > next_index_) outcome_.gaps += e.window_index() - next_index_;
    next_index_ = e.window_index() + 1;
    ++outcome_.windows;
  }

  const FleetSchedule& schedule_;
  grpc::ClientContext context_;
  v1::TelemetryChunk first_;  // the first chunk carries the rover id
  v1::TerrainEstimate estimate_;
  std::mutex mutex_;
  std::condition_variable finished_;
  std::vector<Clock::time_point> sent_;
  std::size_t released_ = 0, written_ = 0, sent_count_ = 0;
  bool writing_ = false, writes_done_ = false, done_ = false;
  std::uint64_t next_index_ = 0;
  RoverOutcome outcome_;
};

}  // namespace

std::vector<RoverOutcome> driveRovers(int n, const std::vector<RegolithClient*>& channels,
                                      const FleetSchedule& schedule) {
  const auto& chunks = *schedule.chunks;
  const auto& last_ns = *schedule.last_ns;
  std::vector<std::unique_ptr<RoverStream>> rovers;
  for (int i = 0; i < n; ++i) {
    RegolithClient& channel = *channels[static_cast<std::size_t>(i) * channels.size() / n];
    rovers.push_back(
        std::make_unique<RoverStream>(channel, schedule, absl::StrCat(schedule.name_prefix, i)));
  }
  if (schedule.speed <= 0) {
    for (auto& r : rovers) r->release(chunks.size());
  } else {
    // Due times: rover i's chunk c at start + i * spread / n + (last_ns[c] - first) / speed.
    using Event = std::pair<Clock::time_point, std::pair<int, std::size_t>>;  // rover, chunk
    std::priority_queue<Event, std::vector<Event>, std::greater<>> due;
    const auto offset = [&](std::size_t c) {
      return std::chrono::microseconds(static_cast<std::int64_t>(
          static_cast<double>(last_ns[c] - last_ns.front()) * 1e-3 / schedule.speed));
    };
    for (int i = 0; i < n; ++i) {
      due.push({schedule.start + schedule.spread * i / n + offset(0), {i, 0}});
    }
    while (!due.empty()) {
      const auto [when, what] = due.top();
      std::this_thread::sleep_until(when);
      // Everything due by now goes out in this wake-up.
      const auto now = Clock::now();
      while (!due.empty() && due.top().first <= now) {
        const auto [rover, chunk] = due.top().second;
        due.pop();
        rovers[rover]->release(chunk + 1);
        if (chunk + 1 < chunks.size()) {
          due.push({schedule.start + schedule.spread * rover / n + offset(chunk + 1),
                    {rover, chunk + 1}});
        }
      }
    }
  }
  std::vector<RoverOutcome> outcomes;
  for (auto& r : rovers) outcomes.push_back(r->wait());
  return outcomes;
}

}  // namespace regolith::clients
