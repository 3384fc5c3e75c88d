#include "JsonBridge.h"

#include <google/protobuf/util/json_util.h>

#include <nlohmann/json.hpp>

#include "absl/strings/escaping.h"
#include "absl/strings/str_cat.h"

namespace regolith::view {

std::string toJson(const google::protobuf::Message& message) {
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  std::string out;
  if (!google::protobuf::util::MessageToJsonString(message, &out, options).ok()) return "{}";
  return out;
}

absl::Status fromJson(const std::string& json, google::protobuf::Message* message) {
  google::protobuf::util::JsonParseOptions options;
  const auto status = google::protobuf::util::JsonStringToMessage(json, message, options);
  if (status.ok()) return absl::OkStatus();
  return absl::InvalidArgumentError(absl::StrCat("request body is not a ",
                                                 message->GetTypeName(), ": ", status.message().ToString()));
}

std::string mapUpdateJson(const v1::MapUpdate& update) {
  nlohmann::json tiles = nlohmann::json::array();
  for (const auto& tile : update.tiles()) {
    nlohmann::json layers = nlohmann::json::object();
    for (const auto& layer : tile.layers()) {
      const auto& v = layer.values();
      layers[layer.name()] = absl::Base64Escape(absl::string_view(
          reinterpret_cast<const char*>(v.data()), static_cast<std::size_t>(v.size()) * 4));
    }
    const auto& g = tile.geometry();
    tiles.push_back({{"row", tile.tile_row()},
                     {"column", tile.tile_column()},
                     {"geometry",
                      {{"min_x_m", g.min_x_m()},
                       {"min_y_m", g.min_y_m()},
                       {"resolution_m", g.resolution_m()},
                       {"columns", g.columns()},
                       {"rows", g.rows()}}},
                     {"layers", std::move(layers)}});
  }
  return nlohmann::json{{"type", "map"},
                        {"map_version", update.map_version()},
                        {"initial", update.initial()},
                        {"reset", update.reset()},
                        {"more", update.more()},
                        {"tiles", std::move(tiles)}}
      .dump();
}

std::string fleetUpdateJson(const v1::FleetUpdate& update) {
  return absl::StrCat(R"({"type":"fleet","update":)", toJson(update), "}");
}

int httpStatusOf(absl::StatusCode code) {
  switch (code) {
    case absl::StatusCode::kOk:
      return 200;
    case absl::StatusCode::kInvalidArgument:
    case absl::StatusCode::kOutOfRange:
      return 400;
    case absl::StatusCode::kUnauthenticated:
      return 401;
    case absl::StatusCode::kPermissionDenied:
      return 403;
    case absl::StatusCode::kNotFound:
      return 404;
    case absl::StatusCode::kAlreadyExists:
    case absl::StatusCode::kAborted:
      return 409;
    case absl::StatusCode::kFailedPrecondition:
      return 412;
    case absl::StatusCode::kResourceExhausted:
      return 429;
    case absl::StatusCode::kUnavailable:
      return 502;  // the regolith server behind the gateway is not reachable
    case absl::StatusCode::kDeadlineExceeded:
      return 504;
    default:
      return 500;
  }
}

std::string errorJson(const absl::Status& status) {
  return nlohmann::json{{"code", absl::StatusCodeToString(status.code())},
                        {"message", std::string(status.message())}}
      .dump();
}

}  // namespace regolith::view
