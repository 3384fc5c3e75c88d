#include "regolith/mapping/ClassCatalogue.h"

#include <yaml-cpp/yaml.h>

#include <cmath>
#include <set>

#include "absl/strings/str_cat.h"

namespace regolith::mapping {

ClassCatalogue::ClassCatalogue(std::vector<TerrainClass> classes) : classes_(std::move(classes)) {}

ClassCatalogue ClassCatalogue::rockAndSand() {
  return ClassCatalogue({{"rock", 0.3, false}, {"sand", 2.0, false}});
}

absl::StatusOr<ClassCatalogue> ClassCatalogue::fromYaml(const std::string& path) {
  try {
    const YAML::Node root = YAML::LoadFile(path);
    const YAML::Node list = root["classes"];
    if (!list || !list.IsSequence()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ": missing sequence 'classes'"));
    }
    std::vector<TerrainClass> classes;
    std::set<std::string> seen;
    for (std::size_t i = 0; i < list.size(); ++i) {
      const auto& n = list[i];
      if (!n["name"])
        return absl::InvalidArgumentError(absl::StrCat(path, ": classes[", i, "]: missing 'name'"));
      TerrainClass c;
      c.name = n["name"].as<std::string>();
      c.cost = n["cost"] ? n["cost"].as<double>() : 0.0;
      c.lethal = n["lethal"] ? n["lethal"].as<bool>() : false;
      if (!std::isfinite(c.cost) || c.cost < 0) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": classes[", i, "].cost must be >= 0"));
      }
      if (!seen.insert(c.name).second) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": classes[", i, "]: duplicate name '", c.name, "'"));
      }
      classes.push_back(c);
    }
    if (classes.size() < 2)
      return absl::InvalidArgumentError(absl::StrCat(path, ": needs at least 2 classes"));
    return ClassCatalogue(std::move(classes));
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", e.what()));
  }
}

std::vector<std::string> ClassCatalogue::names() const {
  std::vector<std::string> out;
  for (const auto& c : classes_) out.push_back(c.name);
  return out;
}

double ClassCatalogue::meanCost() const {
  double sum = 0;
  for (const auto& c : classes_) sum += c.cost;
  return classes_.empty() ? 0 : sum / classes_.size();
}

}  // namespace regolith::mapping
