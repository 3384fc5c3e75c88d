#include "regolith/server/YamlConfig.h"

#include <yaml-cpp/yaml.h>

#include <algorithm>
#include <cstdlib>
#include <sstream>

namespace regolith::server {
namespace {

void collect(const YAML::Node& node, std::vector<std::string> parents,
             std::vector<CLI::ConfigItem>& out) {
  for (const auto& kv : node) {
    const std::string key = kv.first.as<std::string>();
    const YAML::Node& value = kv.second;
    CLI::ConfigItem item;
    item.parents = parents;
    item.name = key;
    if (value.IsMap()) {
      auto nested = parents;
      nested.push_back(key);
      collect(value, nested, out);
      continue;
    }
    if (value.IsScalar()) {
      item.inputs = {value.as<std::string>()};
    } else if (value.IsSequence()) {
      for (const auto& v : value) {
        if (!v.IsScalar()) {
          throw CLI::ConversionError(item.fullname(), "list items must be scalars");
        }
        item.inputs.push_back(v.as<std::string>());
      }
    } else if (value.IsNull()) {
      continue;  // `key:` with nothing after it leaves the default
    }
    out.push_back(std::move(item));
  }
}

std::string yamlQuoted(const std::string& s) {
  YAML::Emitter e;
  e << YAML::DoubleQuoted << s;
  return e.c_str();
}

}  // namespace

std::vector<CLI::ConfigItem> YamlConfig::from_config(std::istream& input) const {
  YAML::Node root;
  try {
    root = YAML::Load(input);
  } catch (const YAML::Exception& e) {
    throw CLI::ConversionError("config", e.what());
  }
  std::vector<CLI::ConfigItem> items;
  if (root.IsNull()) return items;
  if (!root.IsMap()) throw CLI::ConversionError("config", "the file must be a YAML map");
  try {
    collect(root, {}, items);
  } catch (const YAML::Exception& e) {  // e.g. a key that is itself a map (found by fuzz/parsers)
    throw CLI::ConversionError("config", e.what());
  }
  return items;
}

std::string YamlConfig::to_config(const CLI::App* app, bool default_also, bool write_description,
                                  std::string prefix) const {
  std::ostringstream out;
  if (write_description && prefix.empty()) {
    out << "# " << app->get_description() << "\n";
    out << "# Every option of the command line; flags given there override this file.\n\n";
  }
  for (const CLI::Option* opt : app->get_options({})) {
    if (opt->get_lnames().empty() || !opt->get_configurable() || opt == app->get_config_ptr() ||
        opt == app->get_help_ptr())
      continue;
    const std::string name = opt->get_lnames().front();
    std::vector<std::string> values = opt->reduced_results();
    if (values.empty() && default_also && !opt->get_default_str().empty()) {
      values = {opt->get_default_str()};
    }
    if (write_description && !opt->get_description().empty()) {
      out << prefix << "# " << opt->get_description() << "\n";
    }
    const bool list = opt->get_expected_max() > 1 ||
                      (values.size() == 1 && values[0].find(',') != std::string::npos &&
                       opt->get_delimiter() == ',');
    if (values.empty()) {
      out << prefix << "# " << name << ":\n";
    } else if (list) {
      std::vector<std::string> items;
      for (auto v : values) {
        v.erase(std::remove_if(v.begin(), v.end(), [](char c) { return c == '[' || c == ']'; }),
                v.end());
        std::stringstream ss(v);
        std::string part;
        while (std::getline(ss, part, ',')) {
          part.erase(0, part.find_first_not_of(' '));
          items.push_back(part);
        }
      }
      out << prefix << name << ": [";
      for (std::size_t i = 0; i < items.size(); ++i) out << (i ? ", " : "") << items[i];
      out << "]\n";
    } else if (opt->get_type_size() == 0) {  // a flag
      out << prefix << name << ": " << (values[0] == "0" || values[0] == "false" ? "false" : "true")
          << "\n";
    } else {
      char* end = nullptr;
      std::strtod(values[0].c_str(), &end);
      const bool number = !values[0].empty() && end && *end == '\0';
      out << prefix << name << ": " << (number ? values[0] : yamlQuoted(values[0])) << "\n";
    }
    if (write_description) out << "\n";
  }
  for (const CLI::App* sub : app->get_subcommands({})) {
    if (sub->get_name().empty()) continue;
    out << prefix << sub->get_name() << ":\n";
    out << to_config(sub, default_also, write_description, prefix + "  ");
  }
  return out.str();
}

}  // namespace regolith::server
