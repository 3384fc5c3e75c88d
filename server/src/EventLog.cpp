#include "regolith/server/EventLog.h"

#include <algorithm>

#include "absl/time/clock.h"
#include "absl/time/time.h"

namespace regolith::server {
namespace {

const char* name(LogLevel l) {
  switch (l) {
    case LogLevel::kDebug:
      return "debug";
    case LogLevel::kInfo:
      return "info";
    case LogLevel::kWarning:
      return "warning";
    case LogLevel::kError:
      return "error";
  }
  return "info";
}

// Strings from clients (rover ids, peers, messages) must not forge a line or a key=value pair:
// one that is not a plain word is written as a JSON string, control characters escaped.
std::string textValue(const nlohmann::json& v) {
  if (v.is_string()) {
    const auto& s = v.get_ref<const std::string&>();
    const bool plain = !s.empty() && std::none_of(s.begin(), s.end(), [](char ch) {
      const auto c = static_cast<unsigned char>(ch);
      return c <= 0x20 || c == 0x7f || c == '"' || c == '=' || c == '\\';
    });
    if (plain) return s;
  }
  return v.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
}

}  // namespace

bool parseLogLevel(absl::string_view text, LogLevel* level) {
  for (auto l : {LogLevel::kDebug, LogLevel::kInfo, LogLevel::kWarning, LogLevel::kError}) {
    if (text == name(l)) {
      *level = l;
      return true;
    }
  }
  return false;
}

void EventLog::log(LogLevel level, absl::string_view event, const nlohmann::json& fields) {
  if (level < min_level_) return;
  const std::string ts = absl::FormatTime("%Y-%m-%dT%H:%M:%E3SZ", absl::Now(), absl::UTCTimeZone());
  std::string line;
  if (json_) {
    nlohmann::json j = {{"ts", ts}, {"level", name(level)}, {"event", std::string(event)}};
    if (fields.is_object()) {
      for (const auto& [k, v] : fields.items()) j[k] = v;
    }
    line = j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace);
  } else {
    std::string upper = name(level);
    for (auto& c : upper) c = static_cast<char>(std::toupper(static_cast<unsigned char>(c)));
    line = ts + " " + upper + " " + std::string(event);
    if (fields.is_object()) {
      for (const auto& [k, v] : fields.items()) line += " " + k + "=" + textValue(v);
    }
  }
  std::lock_guard lock(mutex_);
  out_ << line << '\n';
  out_.flush();
}

}  // namespace regolith::server
