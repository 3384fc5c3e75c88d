#include "regolith/server/WindowBatcher.h"

#include <algorithm>

#include "absl/strings/str_cat.h"

namespace regolith::server {

WindowBatcher::WindowBatcher(BatcherOptions options, std::shared_ptr<mapping::DurableMap> map,
                             ServiceMetrics* metrics)
    : options_(options), map_(std::move(map)), metrics_(metrics) {
  options_.threads = std::max(1, options_.threads);
  options_.max_batch_windows = std::max(1, options_.max_batch_windows);
  options_.max_queued_windows = std::max(1, options_.max_queued_windows);
  for (int i = 0; i < options_.threads; ++i) threads_.emplace_back([this] { run(); });
}

WindowBatcher::~WindowBatcher() {
  std::vector<std::function<void()>> waiters;
  {
    std::lock_guard lock(mutex_);
    stopping_ = true;
    waiters.swap(room_waiters_);
  }
  work_.notify_all();
  for (auto& t : threads_) t.join();
  for (auto& w : waiters) w();
}

std::size_t WindowBatcher::queued() const {
  std::lock_guard lock(mutex_);
  return queue_.size();
}

void WindowBatcher::enqueue(ReadyWindow window, Completion done) {
  {
    std::lock_guard lock(mutex_);
    if (!stopping_) {
      queue_.push_back({std::move(window), std::move(done)});
      work_.notify_one();
      return;
    }
  }
  done(absl::UnavailableError("the server is shutting down"));
}

bool WindowBatcher::waitForRoom(std::function<void()> ready) {
  std::lock_guard lock(mutex_);
  if (stopping_ || queue_.size() < static_cast<std::size_t>(options_.max_queued_windows))
    return false;
  if (metrics_) metrics_->queueFullWait();
  room_waiters_.push_back(std::move(ready));
  return true;
}

void WindowBatcher::run() {
  std::vector<Job> batch;
  std::vector<std::function<void()>> waiters;
  for (;;) {
    {
      std::unique_lock lock(mutex_);
      work_.wait(lock, [&] { return stopping_ || !queue_.empty(); });
      if (queue_.empty()) return;  // stopping, and everything queued is done
      // The longest run of queued windows for the same model, from the head (FIFO).
      const auto* model = queue_.front().window.model.get();
      batch.clear();
      while (!queue_.empty() && queue_.front().window.model.get() == model &&
             static_cast<int>(batch.size()) < options_.max_batch_windows) {
        batch.push_back(std::move(queue_.front()));
        queue_.pop_front();
      }
      if (queue_.size() < static_cast<std::size_t>(options_.max_queued_windows))
        waiters.swap(room_waiters_);
    }
    for (auto& w : waiters) w();
    waiters.clear();
    process(batch);
  }
}

void WindowBatcher::process(std::vector<Job>& batch) {
  const auto fail = [&](const absl::Status& s) {
    for (auto& job : batch) job.done(s);
  };
  const auto& model = batch.front().window.model;
  const auto& info = model->bundle->info();
  const std::size_t size =
      info.input_channels.size() * static_cast<std::size_t>(info.windows.window_samples);
  std::vector<float> raw(size * batch.size());
  for (std::size_t i = 0; i < batch.size(); ++i) {
    if (batch[i].window.raw.size() != size) {
      return fail(absl::InternalError(absl::StrCat("window of ", batch[i].window.raw.size(),
                                                   " values for a model reading ", size)));
    }
    std::copy(batch[i].window.raw.begin(), batch[i].window.raw.end(), raw.begin() + i * size);
  }
  auto prediction = model->bundle->predictRaw(raw.data(), static_cast<int>(batch.size()));
  if (!prediction.ok()) return fail(prediction.status());
  if (metrics_) metrics_->batchClassified(static_cast<int>(batch.size()));

  const int K = static_cast<int>(prediction->mean_probabilities.cols());
  std::vector<ClassifiedWindow> out(batch.size());
  std::vector<mapping::MapStore::Entry> entries;
  std::vector<std::size_t> entry_of;  // batch index of each entry
  for (std::size_t i = 0; i < batch.size(); ++i) {
    auto& c = out[i];
    c.model = model;
    c.ready_at = batch[i].window.ready_at;
    c.probabilities.resize(K);
    for (int k = 0; k < K; ++k)
      c.probabilities[k] = prediction->mean_probabilities(static_cast<Eigen::Index>(i), k);
    c.predictive_entropy = prediction->predictive_entropy[static_cast<Eigen::Index>(i)];
    c.expected_entropy = prediction->expected_entropy[static_cast<Eigen::Index>(i)];
    c.mutual_information = prediction->mutual_information[static_cast<Eigen::Index>(i)];
    c.mc_samples = prediction->mc_samples;
    if (prediction->novelty_score.size() > 0) {
      c.novelty_score = prediction->novelty_score[static_cast<Eigen::Index>(i)];
      c.novel = classifier::isNovel(c.novelty_score);
    }
    auto& w = batch[i].window;
    if (w.observation.track_m.empty()) continue;
    w.observation.probabilities = c.probabilities;
    w.observation.predictive_entropy = c.predictive_entropy;
    w.observation.mutual_information = c.mutual_information;
    w.observation.novel = c.novel;
    entries.push_back({w.rover_id, std::move(w.observation)});
    entry_of.push_back(i);
  }
  if (!entries.empty()) {
    auto cells = map_->fuseBatch(entries);
    if (!cells.ok()) return fail(cells.status());
    for (std::size_t e = 0; e < entry_of.size(); ++e) out[entry_of[e]].fused_cells = (*cells)[e];
  }
  for (std::size_t i = 0; i < batch.size(); ++i) batch[i].done(std::move(out[i]));
}

}  // namespace regolith::server
