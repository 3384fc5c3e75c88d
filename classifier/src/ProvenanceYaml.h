#pragma once
// The `provenance:` section of bundle.yaml (classifier-internal: ModelBundle reads and writes it).

#include <yaml-cpp/yaml.h>

#include <string>

#include "absl/status/statusor.h"
#include "regolith/classifier/Provenance.h"

namespace regolith::classifier {

void writeProvenance(YAML::Emitter& y, const Provenance& provenance);
// InvalidArgument naming `file` and the key for a value of the wrong type.
absl::StatusOr<Provenance> readProvenance(const YAML::Node& node, const std::string& file);

}  // namespace regolith::classifier
