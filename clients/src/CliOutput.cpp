#include "CliOutput.h"

#include <google/protobuf/descriptor.h>
#include <google/protobuf/message.h>
#include <google/protobuf/util/json_util.h>

#include <fstream>
#include <iostream>

#include "absl/strings/str_format.h"

namespace regolith::clients {

std::string noveltyShareText(double share) {
  return absl::StrFormat("novelty flag set to %g %% of validation windows (known terrain)",
                         100.0 * share);
}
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

void writeJsonLine(const std::string& path, const nlohmann::json& j) {
  if (path.empty()) return;
  if (path == "-") {
    std::ostream(g_stdout) << j.dump() << std::endl;
  } else {
    std::ofstream(path, std::ios::app) << j.dump() << "\n";
  }
}

namespace {

using google::protobuf::FieldDescriptor;

bool isInt64(const FieldDescriptor* f) {
  return f->cpp_type() == FieldDescriptor::CPPTYPE_INT64 ||
         f->cpp_type() == FieldDescriptor::CPPTYPE_UINT64;
}

// The JSON printer writes int64 as strings; back to numbers, following the descriptor.
void int64AsNumbers(const google::protobuf::Descriptor* d, nlohmann::json& j);

void fixValue(const FieldDescriptor* f, nlohmann::json& v) {
  if (isInt64(f) && v.is_string()) {
    const auto& text = v.get_ref<const std::string&>();
    if (f->cpp_type() == FieldDescriptor::CPPTYPE_INT64) {
      v = std::stoll(text);
    } else {
      v = std::stoull(text);
    }
  } else if (f->cpp_type() == FieldDescriptor::CPPTYPE_MESSAGE && v.is_object()) {
    int64AsNumbers(f->message_type(), v);
  }
}

void int64AsNumbers(const google::protobuf::Descriptor* d, nlohmann::json& j) {
  for (int i = 0; i < d->field_count(); ++i) {
    const FieldDescriptor* f = d->field(i);
    auto it = j.find(f->name());
    if (it == j.end()) continue;
    if (f->is_map()) {
      const FieldDescriptor* value = f->message_type()->map_value();
      for (auto& [key, v] : it->items()) fixValue(value, v);
    } else if (f->is_repeated()) {
      for (auto& v : *it) fixValue(f, v);
    } else {
      fixValue(f, *it);
    }
  }
}

}  // namespace

nlohmann::json protoToJson(const google::protobuf::Message& m) {
  std::string text;
  google::protobuf::util::JsonPrintOptions options;
  options.preserve_proto_field_names = true;
  options.always_print_primitive_fields = true;
  if (!google::protobuf::util::MessageToJsonString(m, &text, options).ok()) return nullptr;
  nlohmann::json j = nlohmann::json::parse(text);
  int64AsNumbers(m.GetDescriptor(), j);
  return j;
}

}  // namespace regolith::clients
