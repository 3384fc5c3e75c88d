#include "regolith/tuning/RunExecutor.h"

#include <atomic>
#include <chrono>
#include <cmath>
#include <mutex>
#include <thread>

#include "absl/strings/str_cat.h"

namespace regolith::tuning {
namespace {

class ThreadExecutor final : public RunExecutor {
 public:
  ThreadExecutor(Objective objective, int threads)
      : objective_(std::move(objective)), threads_(std::max(1, threads)) {}

  absl::Status evaluate(const std::vector<RunRequest>& requests, const Finished& finished,
                        const MayStart& may_start) override {
    std::atomic<std::size_t> next{0};
    std::mutex mutex;  // one `finished` call at a time
    const auto work = [&] {
      for (std::size_t i; (i = next.fetch_add(1)) < requests.size();) {
        if (may_start && !may_start()) continue;
        RunResult r = evaluateRun(objective_, requests[i]);
        std::lock_guard lock(mutex);
        finished(i, std::move(r));
      }
    };
    std::vector<std::thread> threads;
    const int n = std::min<int>(threads_, static_cast<int>(requests.size()));
    for (int t = 1; t < n; ++t) threads.emplace_back(work);
    work();
    for (auto& t : threads) t.join();
    return absl::OkStatus();
  }

 private:
  Objective objective_;
  int threads_;
};

}  // namespace

RunResult evaluateRun(const Objective& objective, const RunRequest& request) {
  RunResult r;
  const auto t0 = std::chrono::steady_clock::now();
  try {
    auto out = objective(request.config, request.context);
    if (!out.ok()) {
      r.failed = true, r.error = std::string(out.status().message());
    } else if (!std::isfinite(out->loss)) {
      r.failed = true, r.error = "loss is not finite";
      r.metrics = out->metrics;
    } else {
      r.loss = out->loss, r.metrics = out->metrics;
    }
  } catch (const std::exception& e) {
    r.failed = true, r.error = absl::StrCat("exception: ", e.what());
  }
  if (r.failed) r.loss = INFINITY;
  r.seconds = std::chrono::duration<double>(std::chrono::steady_clock::now() - t0).count();
  return r;
}

std::unique_ptr<RunExecutor> threadExecutor(Objective objective, int threads) {
  return std::make_unique<ThreadExecutor>(std::move(objective), threads);
}

nlohmann::json runRequestJson(const RunRequest& q) {
  nlohmann::json config = nlohmann::json::object();
  for (const auto& [k, v] : q.config.numbers) config[k] = v;
  for (const auto& [k, v] : q.config.categories) config[k] = v;
  return {{"config", config},
          {"config_id", q.context.config_id},
          {"budget", q.context.budget},
          // 64-bit seeds do not survive a JSON double: sent as a decimal string.
          {"seed", std::to_string(q.context.seed)},
          {"max_budget", q.context.max_budget}};
}

absl::StatusOr<RunRequest> runRequestFromJson(const nlohmann::json& j) {
  try {
    RunRequest q;
    for (const auto& [k, v] : j.at("config").items()) {
      if (v.is_string()) {
        q.config.categories[k] = v.get<std::string>();
      } else {
        q.config.numbers[k] = v.get<double>();
      }
    }
    q.context.config_id = j.at("config_id").get<std::string>();
    q.context.budget = j.at("budget").get<double>();
    q.context.seed = std::stoull(j.at("seed").get<std::string>());
    q.context.max_budget = j.at("max_budget").get<bool>();
    return q;
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("run request: ", e.what()));
  }
}

nlohmann::json runResultJson(const RunResult& r) {
  return {{"loss", r.failed ? nlohmann::json(nullptr) : nlohmann::json(r.loss)},
          {"failed", r.failed},
          {"error", r.error},
          {"metrics", r.metrics},
          {"seconds", r.seconds},
          {"lost_attempts", r.lost_attempts}};
}

absl::StatusOr<RunResult> runResultFromJson(const nlohmann::json& j) {
  try {
    RunResult r;
    r.failed = j.at("failed").get<bool>();
    r.loss = r.failed ? INFINITY : j.at("loss").get<double>();
    r.error = j.at("error").get<std::string>();
    r.metrics = j.at("metrics");
    r.seconds = j.at("seconds").get<double>();
    r.lost_attempts = j.value("lost_attempts", nlohmann::json::array());
    return r;
  } catch (const std::exception& e) {
    return absl::InvalidArgumentError(absl::StrCat("run result: ", e.what()));
  }
}

}  // namespace regolith::tuning
