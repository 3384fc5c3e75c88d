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

}  // namespace regolith::classifier
