#include "regolith/classifier/DatasetSpec.h"

#include <yaml-cpp/yaml.h>

#include <filesystem>
#include <fstream>
#include <set>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "regolith/telemetry/ChannelLayout.h"
#include "regolith/telemetry/CsvTable.h"

namespace regolith::classifier {
namespace fs = std::filesystem;
namespace {

absl::Status keyError(const std::string& file, const std::string& key, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(file, ": ", key, ": ", what));
}

// One entry of `streams` (YAML exceptions propagate to the caller's handler).
absl::StatusOr<StreamSpec> readStream(const YAML::Node& n, const std::string& path,
                                      const std::string& key) {
  StreamSpec s;
  if (!n["name"]) return keyError(path, key + ".name", "required");
  s.name = n["name"].as<std::string>();
  if (n["prefix"]) s.prefix = n["prefix"].as<std::string>();
  if (n["time_column"]) s.time_column = n["time_column"].as<std::string>();
  if (n["time_unit"]) s.time_unit = n["time_unit"].as<std::string>();
  if (!n["channels"]) return keyError(path, key + ".channels", "required");
  s.channels = n["channels"].as<std::vector<std::string>>();
  if (n["resample"]) {
    const auto mode = n["resample"].as<std::string>();
    if (mode == "linear") {
      s.resample = ResampleMode::kLinear;
    } else if (mode == "hold") {
      s.resample = ResampleMode::kHold;
    } else {
      return keyError(path, key + ".resample", absl::StrCat("'", mode, "' is not linear or hold"));
    }
  }
  if (n["role"]) {
    const auto role = n["role"].as<std::string>();
    if (role != "pose" && role != "input")
      return keyError(path, key + ".role", "must be input or pose");
    s.input = role == "input";
  }
  return s;
}

}  // namespace

absl::StatusOr<DatasetSpec> DatasetSpec::load(const std::string& path,
                                              const std::string& root_override) {
  YAML::Node root;
  try {
    root = YAML::LoadFile(path);
  } catch (const YAML::BadFile&) {
    return absl::NotFoundError(absl::StrCat(path, ": cannot open dataset spec"));
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.what()));
  }
  DatasetSpec spec;
  spec.source = path;
  try {
    if (!root.IsMap()) return keyError(path, "(top level)", "expected a mapping");
    static const std::set<std::string> known = {"root",    "layout",       "rate_hz", "classes",
                                                "streams", "label_column", "idle"};
    for (const auto& kv : root) {
      if (!known.count(kv.first.as<std::string>())) {
        return keyError(path, kv.first.as<std::string>(), "unknown key");
      }
    }
    const std::string r = root_override.empty()
                              ? (root["root"] ? root["root"].as<std::string>() : "")
                              : root_override;
    if (r.empty()) return keyError(path, "root", "required (or give the root on the command line)");
    spec.root = root_override.empty() && fs::path(r).is_relative()
                    ? (fs::path(path).parent_path() / r).lexically_normal().string()
                    : r;
    if (!root["layout"]) return keyError(path, "layout", "required: class-folders or labelled-csv");
    const auto layout = root["layout"].as<std::string>();
    if (layout == "class-folders") {
      spec.layout = Layout::kClassFolders;
    } else if (layout == "labelled-csv") {
      spec.layout = Layout::kLabelledCsv;
    } else {
      return keyError(path, "layout",
                      absl::StrCat("'", layout, "' is not class-folders or labelled-csv"));
    }
    if (!root["rate_hz"]) return keyError(path, "rate_hz", "required");
    spec.rate_hz = root["rate_hz"].as<double>();
    if (root["classes"]) spec.classes = root["classes"].as<std::vector<std::string>>();
    if (root["label_column"]) spec.label_column = root["label_column"].as<std::string>();
    const YAML::Node streams = root["streams"];
    if (!streams || !streams.IsSequence() || streams.size() == 0) {
      return keyError(path, "streams", "required: a non-empty list");
    }
    for (std::size_t i = 0; i < streams.size(); ++i) {
      auto stream = readStream(streams[i], path, absl::StrCat("streams[", i, "]"));
      if (!stream.ok()) return stream.status();
      spec.streams.push_back(std::move(*stream));
    }
    if (const YAML::Node idle = root["idle"]) {
      if (idle["speed_channels"])
        spec.idle.speed_channels = idle["speed_channels"].as<std::vector<std::string>>();
      if (idle["threshold"]) spec.idle.threshold = idle["threshold"].as<double>();
      if (idle["min_seconds"]) spec.idle.min_seconds = idle["min_seconds"].as<double>();
    }
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": line ", e.mark.line + 1, ": ", e.msg));
  }
  if (auto s = spec.validate(); !s.ok()) return s;
  return spec;
}

absl::Status DatasetSpec::validate() const {
  const std::string& f = source.empty() ? std::string("dataset spec") : source;
  if (!(rate_hz > 0 && rate_hz <= 100000)) return keyError(f, "rate_hz", "must be in (0, 100000]");
  std::set<std::string> names, channels;
  for (std::size_t i = 0; i < streams.size(); ++i) {
    const auto& s = streams[i];
    const std::string key = absl::StrCat("streams[", i, "]");
    if (!names.insert(s.name).second)
      return keyError(f, key + ".name", absl::StrCat("duplicate stream '", s.name, "'"));
    if (layout == Layout::kClassFolders && s.prefix.empty())
      return keyError(f, key + ".prefix", "required for class-folders");
    if (auto u = telemetry::timeUnitToNs(s.time_unit); !u.ok())
      return keyError(f, key + ".time_unit", std::string(u.status().message()));
    if (s.channels.empty()) return keyError(f, key + ".channels", "must not be empty");
    for (const auto& c : s.channels) {
      if (!channels.insert(c).second)
        return keyError(f, key + ".channels", absl::StrCat("channel '", c, "' appears twice"));
    }
  }
  for (const auto& c : idle.speed_channels) {
    if (!channels.count(c))
      return keyError(f, "idle.speed_channels", absl::StrCat("'", c, "' is not a stream channel"));
  }
  if (idle.threshold < 0 || idle.min_seconds < 0)
    return keyError(f, "idle", "threshold and min_seconds must be >= 0");
  std::set<std::string> classes_seen;
  for (const auto& c : classes) {
    if (!classes_seen.insert(c).second)
      return keyError(f, "classes", absl::StrCat("duplicate class '", c, "'"));
  }
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::string>> DatasetSpec::inputChannels(
    const std::string& input_set) const {
  std::vector<std::string> wanted = absl::StrSplit(input_set, ',', absl::SkipEmpty());
  const bool all = wanted.size() == 1 && wanted[0] == "fused";
  std::vector<std::string> out;
  for (const auto& w : wanted) {
    if (all) break;
    const bool found = std::any_of(streams.begin(), streams.end(),
                                   [&](const StreamSpec& s) { return s.name == w; });
    if (!found) {
      std::string known;
      for (const auto& s : streams) known += (known.empty() ? "" : ", ") + s.name;
      return absl::InvalidArgumentError(
          absl::StrCat("input stream '", w, "' is not one of ", known, " (or fused)"));
    }
  }
  for (const auto& s : streams) {
    const bool chosen =
        all ? s.input : std::find(wanted.begin(), wanted.end(), s.name) != wanted.end();
    if (chosen) out.insert(out.end(), s.channels.begin(), s.channels.end());
  }
  if (out.empty())
    return absl::InvalidArgumentError(
        absl::StrCat("input set '", input_set, "' selects no channels"));
  return out;
}

DatasetSpec simulatorSpec(const std::string& root, const std::vector<std::string>& classes,
                          int wheels, double rate_hz) {
  DatasetSpec spec;
  spec.root = root;
  spec.layout = Layout::kLabelledCsv;
  spec.rate_hz = rate_hz;
  spec.classes = classes;
  spec.streams = {{"imu", "", "time_ns", "ns", telemetry::ChannelLayout::imuNames(),
                   ResampleMode::kLinear, true},
                  {"joints", "", "time_ns", "ns", telemetry::ChannelLayout::wheelNames(wheels),
                   ResampleMode::kLinear, true},
                  {"pose",
                   "",
                   "time_ns",
                   "ns",
                   {"x_m", "y_m", "z_m", "yaw_rad"},
                   ResampleMode::kLinear,
                   false}};
  // The simulated rover cruises at ~2.5 rad/s wheel speed; stopped, its wheels read ~0.
  const telemetry::ChannelLayout layout(true, wheels);
  for (int w = 0; w < wheels; ++w)
    spec.idle.speed_channels.push_back(layout.names()[layout.wheelOffset(w)]);
  spec.idle.threshold = 0.3;
  spec.idle.min_seconds = 1.0;
  return spec;
}

absl::Status writeSpec(const DatasetSpec& spec, const std::string& path,
                       const std::string& root_as_written) {
  YAML::Emitter y;
  y << YAML::BeginMap;
  y << YAML::Key << "root" << YAML::Value << root_as_written;
  y << YAML::Key << "layout" << YAML::Value
    << (spec.layout == Layout::kClassFolders ? "class-folders" : "labelled-csv");
  y << YAML::Key << "rate_hz" << YAML::Value << spec.rate_hz;
  if (!spec.classes.empty())
    y << YAML::Key << "classes" << YAML::Value << YAML::Flow << spec.classes;
  if (spec.layout == Layout::kLabelledCsv)
    y << YAML::Key << "label_column" << YAML::Value << spec.label_column;
  y << YAML::Key << "streams" << YAML::Value << YAML::BeginSeq;
  for (const auto& s : spec.streams) {
    y << YAML::Flow << YAML::BeginMap;
    y << YAML::Key << "name" << YAML::Value << s.name;
    if (!s.prefix.empty()) y << YAML::Key << "prefix" << YAML::Value << s.prefix;
    y << YAML::Key << "time_column" << YAML::Value << s.time_column;
    y << YAML::Key << "time_unit" << YAML::Value << s.time_unit;
    y << YAML::Key << "channels" << YAML::Value << YAML::Flow << s.channels;
    y << YAML::Key << "resample" << YAML::Value
      << (s.resample == ResampleMode::kHold ? "hold" : "linear");
    if (!s.input) y << YAML::Key << "role" << YAML::Value << "pose";
    y << YAML::EndMap;
  }
  y << YAML::EndSeq;
  if (!spec.idle.speed_channels.empty()) {
    y << YAML::Key << "idle" << YAML::Value << YAML::Flow << YAML::BeginMap;
    y << YAML::Key << "speed_channels" << YAML::Value << YAML::Flow << spec.idle.speed_channels;
    y << YAML::Key << "threshold" << YAML::Value << spec.idle.threshold;
    y << YAML::Key << "min_seconds" << YAML::Value << spec.idle.min_seconds;
    y << YAML::EndMap;
  }
  y << YAML::EndMap;
  std::ofstream out(path);
  out << y.c_str() << "\n";
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write"));
  return absl::OkStatus();
}

}  // namespace regolith::classifier
