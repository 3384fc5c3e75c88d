#include "regolith/telemetry/ChannelLayout.h"

#include <algorithm>
#include <array>
#include <charconv>

#include "absl/strings/str_cat.h"

namespace regolith::telemetry {
namespace {

constexpr std::array<const char*, ChannelLayout::kImuChannels> kImuNames = {"wx", "wy", "wz",
                                                                             "ax", "ay", "az"};
constexpr std::array<const char*, ChannelLayout::kChannelsPerWheel> kWheelSuffixes = {
    "_speed", "_accel", "_effort"};
// Wheel indices are bounded so that a hostile name cannot ask for a huge frame.
constexpr int kMaxWheels = 64;

}  // namespace

std::string Channel::name() const {
  switch (quantity) {
    case Quantity::kAngularVelocity:
      return kImuNames[index];
    case Quantity::kLinearAcceleration:
      return kImuNames[3 + index];
    case Quantity::kWheelSpeed:
      return absl::StrCat("wheel", index, kWheelSuffixes[0]);
    case Quantity::kWheelAcceleration:
      return absl::StrCat("wheel", index, kWheelSuffixes[1]);
    case Quantity::kWheelEffort:
      return absl::StrCat("wheel", index, kWheelSuffixes[2]);
  }
  return {};
}

const char* Channel::unit() const {
  switch (quantity) {
    case Quantity::kAngularVelocity:
    case Quantity::kWheelSpeed:
      return "rad/s";
    case Quantity::kLinearAcceleration:
      return "m/s^2";
    case Quantity::kWheelAcceleration:
      return "rad/s^2";
    case Quantity::kWheelEffort:
      return "N m";
  }
  return "";
}

ChannelLayout::ChannelLayout(bool imu, int wheels) : imu_(imu), wheels_(std::max(0, wheels)) {}

std::optional<Channel> ChannelLayout::parse(std::string_view name) {
  for (int i = 0; i < kImuChannels; ++i) {
    if (name == kImuNames[i]) {
      return Channel{i < 3 ? Quantity::kAngularVelocity : Quantity::kLinearAcceleration, i % 3};
    }
  }
  constexpr std::string_view kWheel = "wheel";
  if (name.substr(0, kWheel.size()) != kWheel) return std::nullopt;
  const char* digits = name.data() + kWheel.size();
  const char* end = name.data() + name.size();
  int wheel = -1;
  const auto [rest, ec] = std::from_chars(digits, end, wheel);
  // Digits only, no sign, no leading zero ("wheel01"), so that each channel has one name.
  if (ec != std::errc() || rest == digits || wheel < 0 || wheel >= kMaxWheels ||
      (*digits == '0' && rest - digits > 1)) {
    return std::nullopt;
  }
  const std::string_view suffix(rest, static_cast<std::size_t>(end - rest));
  constexpr Quantity kWheelQuantities[] = {Quantity::kWheelSpeed, Quantity::kWheelAcceleration,
                                           Quantity::kWheelEffort};
  for (int q = 0; q < kChannelsPerWheel; ++q) {
    if (suffix == kWheelSuffixes[q]) return Channel{kWheelQuantities[q], wheel};
  }
  return std::nullopt;
}

absl::StatusOr<ChannelLayout> ChannelLayout::providing(const std::vector<std::string>& names) {
  bool imu = false;
  int wheels = 0;
  for (const auto& n : names) {
    const auto c = parse(n);
    if (!c) {
      return absl::InvalidArgumentError(absl::StrCat(
          "channel '", n, "' is not a telemetry channel (wx..az or wheel<i>_speed|accel|effort)"));
    }
    if (c->isImu()) {
      imu = true;
    } else {
      wheels = std::max(wheels, c->index + 1);
    }
  }
  return ChannelLayout(imu, wheels);
}

std::vector<std::string> ChannelLayout::imuNames() {
  return std::vector<std::string>(kImuNames.begin(), kImuNames.end());
}

std::vector<std::string> ChannelLayout::wheelNames(int wheels) {
  std::vector<std::string> names;
  names.reserve(static_cast<std::size_t>(kChannelsPerWheel) * std::max(0, wheels));
  for (int w = 0; w < wheels; ++w) {
    for (const char* suffix : kWheelSuffixes) names.push_back(absl::StrCat("wheel", w, suffix));
  }
  return names;
}

std::vector<std::string> ChannelLayout::names() const {
  std::vector<std::string> out;
  if (imu_) out = imuNames();
  for (auto& n : wheelNames(wheels_)) out.push_back(std::move(n));
  return out;
}

std::optional<int> ChannelLayout::indexOf(std::string_view name) const {
  const auto c = parse(name);
  if (!c) return std::nullopt;
  if (c->isImu()) {
    if (!imu_) return std::nullopt;
    return imuOffset() + (c->quantity == Quantity::kLinearAcceleration ? 3 : 0) + c->index;
  }
  if (c->index >= wheels_) return std::nullopt;
  const int q = c->quantity == Quantity::kWheelSpeed          ? 0
                : c->quantity == Quantity::kWheelAcceleration ? 1
                                                              : 2;
  return wheelOffset(c->index) + q;
}

absl::StatusOr<std::vector<int>> ChannelLayout::rowsOf(const std::vector<std::string>& names) const {
  std::vector<int> rows;
  rows.reserve(names.size());
  for (const auto& n : names) {
    const auto i = indexOf(n);
    if (!i) {
      return absl::InvalidArgumentError(absl::StrCat(
          "channel '", n, "' is not carried by telemetry with ", imu_ ? "an IMU and " : "no IMU and ",
          wheels_, " wheels"));
    }
    rows.push_back(*i);
  }
  return rows;
}

}  // namespace regolith::telemetry
