#pragma once
// Structured logs: one line per event, either JSON ({"ts", "level", "event", fields...}) for log
// collectors or `ts LEVEL event key=value ...` for people. Thread-safe; lines never interleave.

#include <mutex>
#include <nlohmann/json.hpp>
#include <ostream>
#include <string>

#include "absl/strings/string_view.h"

namespace regolith::server {

enum class LogLevel { kDebug = 0, kInfo, kWarning, kError };

// "debug", "info", "warning", "error"; false for anything else.
bool parseLogLevel(absl::string_view name, LogLevel* level);

class EventLog {
 public:
  EventLog(std::ostream& out, bool json, LogLevel min_level = LogLevel::kInfo)
      : out_(out), json_(json), min_level_(min_level) {}

  void log(LogLevel level, absl::string_view event, const nlohmann::json& fields = {});
  void info(absl::string_view event, const nlohmann::json& fields = {}) {
    log(LogLevel::kInfo, event, fields);
  }
  void warning(absl::string_view event, const nlohmann::json& fields = {}) {
    log(LogLevel::kWarning, event, fields);
  }
  void error(absl::string_view event, const nlohmann::json& fields = {}) {
    log(LogLevel::kError, event, fields);
  }

 private:
  std::ostream& out_;
  bool json_;
  LogLevel min_level_;
  std::mutex mutex_;
};

}  // namespace regolith::server
