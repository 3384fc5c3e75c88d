#pragma once
// Between the page's JSON and regolith.v1 messages: protobuf's JSON mapping (proto field names,
// zeros printed), map updates with their layer values packed as base64 float32, and absl
// status codes as HTTP statuses with a JSON body naming the code.

#include <google/protobuf/message.h>

#include <string>

#include "absl/status/status.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::view {

std::string toJson(const google::protobuf::Message& message);
// InvalidArgument naming the field for JSON that does not match the message.
absl::Status fromJson(const std::string& json, google::protobuf::Message* message);

// {"type":"map","map_version":..,"initial":..,"reset":..,"more":..,"tiles":[{"row","column",
//  "geometry":{..},"layers":{"<name>":"<base64 float32 LE, rows x columns, north-up>"}}]}
std::string mapUpdateJson(const v1::MapUpdate& update);
// {"type":"fleet", ...FleetUpdate}
std::string fleetUpdateJson(const v1::FleetUpdate& update);

int httpStatusOf(absl::StatusCode code);
// {"code":"PERMISSION_DENIED","message":"..."}
std::string errorJson(const absl::Status& status);

}  // namespace regolith::view
