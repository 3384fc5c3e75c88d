#include "CliOutput.h"

#include <google/protobuf/message.h>
#include <google/protobuf/util/json_util.h>

#include <fstream>
#include <iostream>

namespace regolith::clients {
namespace {
std::streambuf* g_stdout = std::cout.rdbuf();
}

int report(const absl::Status& s, const std::string& what) {
  std::cerr << "regolith " << what << ": " << s << "\n";
  return 10 + static_cast<int>(s.code());
}

void routeHumanOutput(const std::string& json_path) {
  if (json_path == "-") std::cout.rdbuf(std::cerr.rdbuf());
}

void writeJson(const std::string& path, const nlohmann::json& j) {
  if (path.empty()) return;
  if (path == "-") {
    std::ostream(g_stdout) << j.dump(2) << "\n";
  } else {
    std::ofstream(path) << j.dump(2) << "\n";
  }
}

nlohmann::json protoToJson(const google::protobuf::Message& m) {
  std::string text;
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  if (!google::protobuf::util::MessageToJsonString(m, &text, options).ok()) return nullptr;
  return nlohmann::json::parse(text);
}

}  // namespace regolith::clients
