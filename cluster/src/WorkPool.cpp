#include "regolith/cluster/WorkPool.h"

#include <algorithm>
#include <chrono>
#include <condition_variable>
#include <deque>
#include <limits>
#include <map>
#include <mutex>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace regolith::cluster {
namespace {

using Clock = std::chrono::steady_clock;
constexpr std::size_t kDataKept = 4;  // encoded data messages kept for the next worker
constexpr double kBeatEvery_s = 2;    // rank 0's heartbeat to the workers

double secondsSince(Clock::time_point t) {
  return std::chrono::duration<double>(Clock::now() - t).count();
}

}  // namespace

class WorkPool::Dispatcher {
 public:
  Dispatcher(MpiJob& job, PoolOptions o, DataProvider data, std::ostream& progress)
      : job_(job), o_(o), data_(std::move(data)), progress_(progress) {
    workers_.resize(static_cast<std::size_t>(job.size()));
    live_ = job.size() - 1;
    for (auto& w : workers_) w.last_seen = Clock::now();
    thread_ = std::thread([this] { loop(); });
  }

  ~Dispatcher() {
    {
      std::lock_guard lock(mutex_);
      stop_ = true;
    }
    thread_.join();
  }

  absl::Status run(std::vector<Task> tasks, const Done& done,
                   const std::function<bool()>& may_start) {
    Batch batch{std::move(tasks), &done, may_start, 0, absl::OkStatus()};
    std::unique_lock lock(mutex_);
    batch.remaining = batch.tasks.size();
    for (std::size_t i = 0; i < batch.tasks.size(); ++i) queue_.push_back({&batch, i, {}});
    batch_done_.wait(lock, [&] { return batch.remaining == 0; });
    return batch.failure;
  }

  int live() const {
    std::lock_guard lock(mutex_);
    return live_;
  }

 private:
  struct Batch {
    std::vector<Task> tasks;
    const Done* done;
    std::function<bool()> may_start;
    std::size_t remaining = 0;
    absl::Status failure;
  };
  struct Entry {
    Batch* batch;
    std::size_t index;
    nlohmann::json lost;  // earlier attempts
  };
  struct Worker {
    bool lost = false;
    std::optional<Entry> entry;  // the task it works on
    std::uint64_t task_id = 0;
    Clock::time_point started, last_seen;
    std::string host;
    std::vector<std::shared_ptr<MpiJob::Send>> outbox;  // sends still in flight
  };

  void loop() {
    auto last_status = Clock::now(), last_beat = Clock::now();
    for (;;) {
      if (secondsSince(last_beat) >= kBeatEvery_s) {  // so that workers know rank 0 lives
        static const auto empty = std::make_shared<const std::string>();
        for (int r = 1; r < job_.size(); ++r) {
          auto& w = workers_[static_cast<std::size_t>(r)];
          if (!w.lost) w.outbox.push_back(job_.sendAsync(r, Tag::kHeartbeat, empty));
        }
        last_beat = Clock::now();
      }
      // Everything waiting is read before any silence is judged: a dispatcher held up (by a
      // data provider, say) must not take its own delay for a worker's.
      for (auto m = job_.poll(); m; m = job_.poll()) handle(*m);
      checkTimeouts();
      assign();
      for (auto& w : workers_) {
        w.outbox.erase(std::remove_if(w.outbox.begin(), w.outbox.end(),
                                      [](const auto& s) { return MpiJob::sent(*s); }),
                       w.outbox.end());
      }
      if (o_.status_every_s > 0 && secondsSince(last_status) >= o_.status_every_s) {
        printStatus();
        last_status = Clock::now();
      }
      {
        std::lock_guard lock(mutex_);
        const bool busy = std::any_of(workers_.begin(), workers_.end(),
                                      [](const Worker& w) { return w.entry.has_value(); });
        if (stop_ && queue_.empty() && !busy) break;
      }
      std::this_thread::sleep_for(std::chrono::milliseconds(5));
    }
    stopWorkers();
  }

  // Tells every live worker to stop and waits (a little) for the messages to leave.
  void stopWorkers() {
    static const auto empty = std::make_shared<const std::string>();
    for (int r = 1; r < job_.size(); ++r) {
      auto& w = workers_[static_cast<std::size_t>(r)];
      if (!w.lost) w.outbox.push_back(job_.sendAsync(r, Tag::kStop, empty));
    }
    const auto t0 = Clock::now();
    for (auto& w : workers_) {
      if (w.lost) continue;
      for (auto& s : w.outbox) {
        while (!MpiJob::sent(*s) && secondsSince(t0) < 10)
          std::this_thread::sleep_for(std::chrono::milliseconds(5));
      }
    }
    // MPI_Finalize can wait for ever on a lost rank (a send to it that never completes, a fence
    // it never joins): after losses the job ends by MPI_Abort(0) once the results are written.
    if (std::any_of(workers_.begin() + 1, workers_.end(), [](const Worker& w) { return w.lost; }))
      job_.endByAbort();
  }

  void handle(const Incoming& m) {
    const std::string bytes = job_.receive(m);
    auto& w = workers_[static_cast<std::size_t>(m.source)];
    if (w.lost) return;  // a worker given up on stays given up on: its task is elsewhere
    w.last_seen = Clock::now();
    if (m.tag == Tag::kHeartbeat) {
      if (w.host.empty()) w.host = bytes;
      return;
    }
    auto msg = decodeMessage(bytes);
    if (!msg.ok() || !w.entry || msg->header.value("id", std::uint64_t{0}) != w.task_id) return;
    if (m.tag == Tag::kNeedData) {
      sendData(m.source, msg->header.value("key", ""));
    } else if (m.tag == Tag::kResult) {
      TaskResult r;
      r.rank = m.source;
      r.lost_attempts = w.entry->lost;
      if (msg->header.contains("error")) {
        r.message = absl::Status(
            static_cast<absl::StatusCode>(msg->header.value("code", 2)),
            absl::StrCat("rank ", m.source, ": ", msg->header["error"].get<std::string>()));
      } else {
        r.message = Message{msg->header["result"], std::move(msg->blobs)};
      }
      Entry e = *w.entry;
      w.entry.reset();
      finish(e, std::move(r));
    }
  }

  void sendData(int rank, const std::string& key) {
    auto it = std::find_if(data_kept_.begin(), data_kept_.end(),
                           [&](const auto& kv) { return kv.first == key; });
    if (it == data_kept_.end()) {
      Message out;
      out.header["key"] = key;
      auto made = data_(key);
      if (made.ok()) {
        out.header["data"] = std::move(made->header);
        out.blobs = std::move(made->blobs);
      } else {
        out.header["error"] = std::string(made.status().message());
      }
      auto bytes = std::make_shared<const std::string>(encodeMessage(out));
      if (bytes->size() > static_cast<std::size_t>(std::numeric_limits<int>::max())) {
        bytes = std::make_shared<const std::string>(encodeMessage(
            {{{"key", key},
              {"error", absl::StrCat("the data for ", key, " is ", bytes->size(),
                                     " bytes, over MPI's 2 GiB per message; let every rank "
                                     "read it (--mpi-data read)")}},
             {}}));
      }
      data_kept_.emplace_back(key, std::move(bytes));
      if (data_kept_.size() > kDataKept) data_kept_.pop_front();
      it = std::prev(data_kept_.end());
    }
    workers_[static_cast<std::size_t>(rank)].outbox.push_back(
        job_.sendAsync(rank, Tag::kData, it->second));
  }

  void checkTimeouts() {
    for (int r = 1; r < job_.size(); ++r) {
      auto& w = workers_[static_cast<std::size_t>(r)];
      if (w.lost) continue;
      if (secondsSince(w.last_seen) > o_.heartbeat_timeout_s) {
        lose(r, absl::StrFormat("no heartbeat for %.0f s", secondsSince(w.last_seen)));
      } else if (w.entry && o_.task_timeout_s > 0 && secondsSince(w.started) > o_.task_timeout_s) {
        lose(r, absl::StrFormat("its task ran past the %g-s run timeout", o_.task_timeout_s));
      }
    }
  }

  // Gives a worker up: its task goes back to the front of the queue, and the worker, should it
  // be alive after all (hung, stopped, cut off), is told to exit when it next listens.
  void lose(int rank, const std::string& reason) {
    static const auto empty = std::make_shared<const std::string>();
    auto& w = workers_[static_cast<std::size_t>(rank)];
    w.lost = true;
    w.outbox.push_back(job_.sendAsync(rank, Tag::kQuit, empty));
    std::optional<Entry> requeued = std::move(w.entry);
    w.entry.reset();
    progress_ << absl::StrFormat("rank %d%s lost: %s%s\n", rank,
                                 w.host.empty() ? "" : absl::StrCat(" (", w.host, ")"), reason,
                                 requeued ? absl::StrCat("; ", label(*requeued), " requeued") : "");
    progress_.flush();
    std::lock_guard lock(mutex_);
    --live_;
    if (requeued) {
      requeued->lost.push_back({{"rank", rank}, {"host", w.host}, {"reason", reason}});
      queue_.push_front(std::move(*requeued));
    }
  }

  void assign() {
    for (int r = 1; r < job_.size(); ++r) {
      auto& w = workers_[static_cast<std::size_t>(r)];
      if (w.lost || w.entry) continue;
      std::optional<Entry> e;
      {
        std::lock_guard lock(mutex_);
        if (queue_.empty()) break;
        e = std::move(queue_.front());
        queue_.pop_front();
      }
      const Task& t = e->batch->tasks[e->index];
      if (e->batch->may_start && !e->batch->may_start()) {
        settle(*e);  // never started
        continue;
      }
      Message out{{{"id", ++next_id_}, {"data_key", t.data_key}, {"task", t.message.header}},
                  t.message.blobs};
      w.task_id = next_id_;
      w.started = Clock::now();
      w.entry = std::move(e);
      w.outbox.push_back(
          job_.sendAsync(r, Tag::kTask, std::make_shared<const std::string>(encodeMessage(out))));
    }
    std::lock_guard lock(mutex_);
    if (live_ > 0) return;
    while (!queue_.empty()) {  // no one left to run them
      Entry e = std::move(queue_.front());
      queue_.pop_front();
      e.batch->failure = absl::UnavailableError(
          absl::StrCat("every worker rank is lost; ", label(e), " cannot run"));
      --e.batch->remaining;
    }
    batch_done_.notify_all();
  }

  void finish(const Entry& e, TaskResult r) {
    (*e.batch->done)(e.index, std::move(r));
    settle(e);
  }

  void settle(const Entry& e) {
    std::lock_guard lock(mutex_);
    if (--e.batch->remaining == 0) batch_done_.notify_all();
  }

  static std::string label(const Entry& e) { return e.batch->tasks[e.index].label; }

  void printStatus() {
    const auto now = absl::FormatTime("%H:%M:%S", absl::Now(), absl::LocalTimeZone());
    std::size_t queued;
    {
      std::lock_guard lock(mutex_);
      queued = queue_.size();
    }
    progress_ << absl::StrFormat("[%s] %d of %d worker ranks live, %d tasks queued\n", now, live_,
                                 job_.size() - 1, queued);
    for (int r = 1; r < job_.size(); ++r) {
      const auto& w = workers_[static_cast<std::size_t>(r)];
      progress_ << absl::StrFormat(
          "  rank %d%s: %s\n", r, w.host.empty() ? "" : absl::StrCat(" (", w.host, ")"),
          w.lost    ? "lost"
          : w.entry ? absl::StrFormat("%s, %.0f s", label(*w.entry), secondsSince(w.started))
                    : "idle");
    }
    progress_.flush();
  }

  MpiJob& job_;
  const PoolOptions o_;
  const DataProvider data_;
  std::ostream& progress_;
  std::vector<Worker> workers_;  // by rank; [0] unused
  std::deque<std::pair<std::string, std::shared_ptr<const std::string>>> data_kept_;
  std::uint64_t next_id_ = 0;
  std::thread thread_;

  mutable std::mutex mutex_;  // the queue, the batches' counts, live_, stop_
  std::condition_variable batch_done_;
  std::deque<Entry> queue_;
  int live_ = 0;
  bool stop_ = false;
};

WorkPool::WorkPool(MpiJob& job, PoolOptions options, DataProvider data, std::ostream& progress)
    : dispatcher_(std::make_unique<Dispatcher>(job, options, std::move(data), progress)) {}

WorkPool::~WorkPool() = default;

absl::Status WorkPool::run(std::vector<Task> tasks, const Done& done,
                           const std::function<bool()>& may_start) {
  return dispatcher_->run(std::move(tasks), done, may_start);
}

int WorkPool::workers() const { return dispatcher_->live(); }

}  // namespace regolith::cluster
