#pragma once
// The terrain classes a map knows: name, traversal cost per metre (added to the base cost of
// 1), and whether the class is lethal (never to be driven on).

#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::mapping {

struct TerrainClass {
  std::string name;
  double cost = 0;  // >= 0 [per metre, on top of 1]
  bool lethal = false;
};

class ClassCatalogue {
 public:
  ClassCatalogue() = default;
  explicit ClassCatalogue(std::vector<TerrainClass> classes);

  // YAML: `classes: [{name: rock, cost: 0.2}, {name: sand, cost: 1.5, lethal: false}]`.
  static absl::StatusOr<ClassCatalogue> fromYaml(const std::string& path);
  // The paper's two classes: rock (uneven but firm) and sand (deformable: slip and sinkage).
  static ClassCatalogue rockAndSand();

  const std::vector<TerrainClass>& classes() const { return classes_; }
  int size() const { return static_cast<int>(classes_.size()); }
  std::vector<std::string> names() const;
  // Mean cost of the classes: the prior cost of a never-observed cell.
  double meanCost() const;

 private:
  std::vector<TerrainClass> classes_;
};

}  // namespace regolith::mapping
