#pragma once
// How the `regolith` CLI reports: errors as exit codes, results as JSON beside the text.

#include <nlohmann/json.hpp>
#include <string>

#include "absl/status/status.h"

namespace google::protobuf {
class Message;
}

namespace regolith::clients {

// Prints "regolith <what>: <status>" to stderr and returns the exit code: 0 success,
// 1 unexpected, 2 usage, 10 + the canonical status code otherwise (13 INVALID_ARGUMENT,
// 15 NOT_FOUND, 19 FAILED_PRECONDITION, 21 OUT_OF_RANGE, 24 UNAVAILABLE, ...).
int report(const absl::Status& status, const std::string& what);

// With `--json -` the JSON goes alone to stdout and the human-readable output to stderr:
// call once after parsing.
void routeHumanOutput(const std::string& json_path);
// Writes `j` to `path` ("-": stdout; empty: nowhere), indented.
void writeJson(const std::string& path, const nlohmann::json& j);
// One JSON Lines record: `j` on one line, flushed ("-": stdout; a file is appended to).
void writeJsonLine(const std::string& path, const nlohmann::json& j);
// A protobuf message as JSON with the .proto field names, defaults included. Unlike proto3's
// JSON mapping, 64-bit integers are numbers (not strings), so scripts can compare them; keys
// come out sorted, so the output is the same on every call.
nlohmann::json protoToJson(const google::protobuf::Message& message);

// "novelty flag set to S % of validation windows (known terrain)" for ModelInfo's
// novelty_false_alarm (a share in [0, 1]), as `models load` and `info` print it.
std::string noveltyShareText(double share);

}  // namespace regolith::clients
