#include "regolith/classifier/Channels.h"

#include "absl/strings/str_cat.h"

namespace regolith::classifier {

std::vector<std::string> imuChannels() { return {"wx", "wy", "wz", "ax", "ay", "az"}; }

std::vector<std::string> jointChannels(int wheels) {
  std::vector<std::string> names;
  for (int i = 0; i < wheels; ++i) {
    names.push_back(absl::StrCat("wheel", i, "_speed"));
    names.push_back(absl::StrCat("wheel", i, "_accel"));
    names.push_back(absl::StrCat("wheel", i, "_effort"));
  }
  return names;
}

absl::StatusOr<std::vector<std::string>> inputChannels(const std::string& input_set, int wheels) {
  if (input_set == "imu") return imuChannels();
  if (input_set == "joints") return jointChannels(wheels);
  if (input_set == "fused") {
    auto names = imuChannels();
    for (auto& n : jointChannels(wheels)) names.push_back(std::move(n));
    return names;
  }
  return absl::InvalidArgumentError(
      absl::StrCat("input set '", input_set, "' is not one of imu, joints, fused"));
}

}  // namespace regolith::classifier
