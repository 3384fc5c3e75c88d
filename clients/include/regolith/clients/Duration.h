#pragma once
// Wall-clock durations as people type them (`regolith fit --budget 20m`).

#include <string>

#include "absl/status/statusor.h"

namespace regolith::clients {

// "20m", "90s", "1.5h", "1h30m" or plain seconds ("600") -> seconds (> 0); InvalidArgument
// naming `flag` otherwise.
absl::StatusOr<double> parseDuration(const std::string& text,
                                     const std::string& flag = "--budget");

}  // namespace regolith::clients
