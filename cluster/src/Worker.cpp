#include "regolith/cluster/Worker.h"

#include <atomic>
#include <chrono>
#include <cstdlib>
#include <deque>
#include <iostream>
#include <memory>
#include <optional>
#include <thread>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"

namespace regolith::cluster {
namespace {

using Clock = std::chrono::steady_clock;

// The task under way on its own thread, so that the main thread keeps answering rank 0.
class Running {
 public:
  Running(const TaskHandler& handler, Message task, std::shared_ptr<const Message> data,
          std::uint64_t id)
      : id_(id), task_(std::move(task)), data_(std::move(data)) {
    thread_ = std::thread([this, &handler] {
      try {
        result_ = handler(task_, data_.get());
      } catch (const std::exception& e) {
        result_ = absl::InternalError(absl::StrCat("exception: ", e.what()));
      }
      done_ = true;
    });
  }
  ~Running() {
    if (thread_.joinable()) thread_.join();
  }
  bool done() const { return done_; }
  std::uint64_t id() const { return id_; }

  // The result message for rank 0 (call once done()).
  std::string reply() {
    thread_.join();
    Message out;
    out.header["id"] = id_;
    if (result_.ok()) {
      out.header["result"] = std::move(result_->header);
      out.blobs = std::move(result_->blobs);
    } else {
      out.header["error"] = std::string(result_.status().message());
      out.header["code"] = static_cast<int>(result_.status().code());
    }
    return encodeMessage(out);
  }

 private:
  std::uint64_t id_;
  Message task_;
  std::shared_ptr<const Message> data_;
  absl::StatusOr<Message> result_ = absl::UnknownError("not run");
  std::atomic<bool> done_{false};
  std::thread thread_;
};

// Rank 0 is gone: nothing will stop this rank, and MPI_Finalize would wait for the dead rank,
// so the process ends here (a run under way is abandoned; rank 0's rerun redoes it).
[[noreturn]] void giveUp(const MpiJob& job, absl::string_view why) {
  std::cerr << absl::StrFormat("regolith: rank %d: %s; this worker gives up\n", job.rank(), why);
  std::_Exit(1);
}

std::string errorReply(std::uint64_t id, const std::string& error) {
  return encodeMessage({{{"id", id}, {"error", error}, {"code", 9}}, {}});
}

}  // namespace

absl::Status serveTasks(MpiJob& job, const TaskHandler& handler, WorkerOptions o) {
  std::deque<std::pair<std::string, std::shared_ptr<const Message>>> kept;  // data by key
  std::optional<Message> waiting;  // a task whose data was asked for
  std::unique_ptr<Running> running;
  auto last_beat = Clock::now() - std::chrono::hours(1);
  auto last_heard = Clock::now();  // from rank 0
  const auto dataFor = [&](const std::string& key) -> std::shared_ptr<const Message> {
    for (const auto& [k, m] : kept) {
      if (k == key) return m;
    }
    return nullptr;
  };
  const auto start = [&](Message task) {
    const auto id = task.header.value("id", std::uint64_t{0});
    const std::string key = task.header.value("data_key", "");
    auto data = key.empty() ? nullptr : dataFor(key);
    Message inner{task.header["task"], std::move(task.blobs)};
    running = std::make_unique<Running>(handler, std::move(inner), std::move(data), id);
  };
  bool stopping = false;
  for (;;) {
    if (running && running->done()) {
      if (auto s = job.send(0, Tag::kResult, running->reply(), o.rank0_timeout_s); !s.ok())
        giveUp(job, s.message());
      running.reset();
    }
    if (stopping && !running) return absl::OkStatus();
    if (std::chrono::duration<double>(Clock::now() - last_beat).count() >= o.heartbeat_every_s) {
      if (auto s = job.send(0, Tag::kHeartbeat, job.host(), o.rank0_timeout_s); !s.ok())
        giveUp(job, s.message());
      last_beat = Clock::now();
    }
    if (std::chrono::duration<double>(Clock::now() - last_heard).count() > o.rank0_timeout_s) {
      giveUp(job, absl::StrFormat("rank 0 has been silent for %.0f s", o.rank0_timeout_s));
    }
    while (auto m = job.poll(0)) {
      const std::string bytes = job.receive(*m);
      last_heard = Clock::now();
      if (m->tag == Tag::kStop) stopping = true;
      if (m->tag == Tag::kQuit) std::_Exit(3);  // replaced after a timeout: the task may hang
      if (m->tag != Tag::kTask && m->tag != Tag::kData) continue;
      auto msg = decodeMessage(bytes);
      if (!msg.ok()) return msg.status();
      if (m->tag == Tag::kTask) {
        const std::string key = msg->header.value("data_key", "");
        if (!key.empty() && !dataFor(key)) {
          Message ask{{{"id", msg->header["id"]}, {"key", key}}, {}};
          if (auto s = job.send(0, Tag::kNeedData, encodeMessage(ask), o.rank0_timeout_s); !s.ok())
            giveUp(job, s.message());
          waiting = std::move(*msg);
        } else {
          start(std::move(*msg));
        }
        continue;
      }
      const std::string key = msg->header.value("key", "");
      if (msg->header.contains("error")) {
        if (waiting) {
          const auto id = waiting->header.value("id", std::uint64_t{0});
          waiting.reset();
          const auto reply = errorReply(id, msg->header["error"].get<std::string>());
          if (auto s = job.send(0, Tag::kResult, reply, o.rank0_timeout_s); !s.ok())
            giveUp(job, s.message());
        }
        continue;
      }
      kept.emplace_back(key, std::make_shared<const Message>(
                                 Message{msg->header["data"], std::move(msg->blobs)}));
      if (static_cast<int>(kept.size()) > o.data_slots) kept.pop_front();
      if (waiting && waiting->header.value("data_key", "") == key) {
        start(std::move(*waiting));
        waiting.reset();
      }
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(5));
  }
}

}  // namespace regolith::cluster
