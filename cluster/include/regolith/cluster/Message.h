#pragma once
// What ranks of a Regolith MPI job send each other: a JSON header and binary blobs (prepared
// windows, bundle files), framed into one byte string for one MPI message. No MPI here.

#include <nlohmann/json.hpp>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::cluster {

struct Message {
  nlohmann::json header = nlohmann::json::object();
  std::vector<std::string> blobs;
};

// The framing: "RGM1", the header's length and text, the blob count, each blob's length and
// bytes (lengths little-endian 64-bit).
std::string encodeMessage(const Message& m);
// DataLoss naming what is cut short or malformed.
absl::StatusOr<Message> decodeMessage(std::string_view bytes);

}  // namespace regolith::cluster
