#pragma once
// Reading bundle.yaml's fields with errors that name the file and the key (classifier-internal:
// ModelBundle.cpp and NoveltyYaml.cpp).

#include <yaml-cpp/yaml.h>

#include <string>

#include "absl/status/statusor.h"
#include "absl/strings/str_cat.h"

namespace regolith::classifier {

// InvalidArgument naming `file` and `key` when the key is missing or of the wrong type.
template <typename T>
absl::StatusOr<T> required(const YAML::Node& node, const char* key, const std::string& file) {
  // Subscripting a scalar or a list throws; a bundle file's sections are maps.
  if (!node.IsMap() || !node[key])
    return absl::InvalidArgumentError(absl::StrCat(file, ": missing key '", key, "'"));
  try {
    return node[key].as<T>();
  } catch (const YAML::Exception& e) {
    return absl::InvalidArgumentError(absl::StrCat(file, ": key '", key, "': ", e.what()));
  }
}

}  // namespace regolith::classifier
