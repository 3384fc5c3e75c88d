#pragma once
// The telemetry frame's channels: what a rover streams, by name, in one fixed order.
//
//   IMU (body frame):  wx, wy, wz [rad/s], ax, ay, az [m/s^2]
//   per wheel i:       wheel<i>_speed [rad/s], wheel<i>_accel [rad/s^2], wheel<i>_effort [N m]
//
// The simulator writes these columns, the client reads them from a log to stream it, and the
// server lays aligned samples out in this order; a model's input channels are a selection of
// them (ChannelLayout::rowsOf).

#include <optional>
#include <string>
#include <string_view>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::telemetry {

enum class Quantity {
  kAngularVelocity,      // IMU, rad/s
  kLinearAcceleration,   // IMU, m/s^2
  kWheelSpeed,           // rad/s
  kWheelAcceleration,    // rad/s^2
  kWheelEffort,          // N m
};

// One named channel: its quantity, and the IMU axis (0..2: x, y, z) or the wheel index.
struct Channel {
  Quantity quantity;
  int index = 0;

  bool isImu() const {
    return quantity == Quantity::kAngularVelocity || quantity == Quantity::kLinearAcceleration;
  }
  std::string name() const;
  const char* unit() const;
};

class ChannelLayout {
 public:
  static constexpr int kImuChannels = 6;
  static constexpr int kChannelsPerWheel = 3;  // speed, acceleration, effort

  // The frame of a stream that carries the IMU (when `imu`) and then `wheels` wheels.
  ChannelLayout(bool imu, int wheels);

  // The channel a canonical name stands for; nullopt for any other name ("velL", "wheel_x").
  static std::optional<Channel> parse(std::string_view name);
  // The smallest layout that provides every named channel: the IMU when any IMU channel is
  // named, wheels up to the highest wheel named. InvalidArgument naming the first channel that
  // is not a telemetry channel.
  static absl::StatusOr<ChannelLayout> providing(const std::vector<std::string>& names);

  bool hasImu() const { return imu_; }
  int wheels() const { return wheels_; }
  int size() const { return (imu_ ? kImuChannels : 0) + kChannelsPerWheel * wheels_; }
  // Frame positions: the IMU's first channel (0), and wheel w's first (its speed).
  int imuOffset() const { return 0; }
  int wheelOffset(int wheel) const { return (imu_ ? kImuChannels : 0) + kChannelsPerWheel * wheel; }

  // Names in frame order, and the inverse: a name's frame position (nullopt when absent).
  std::vector<std::string> names() const;
  std::optional<int> indexOf(std::string_view name) const;
  // Frame positions of the named channels, in the given order; InvalidArgument naming the
  // first channel this layout does not carry.
  absl::StatusOr<std::vector<int>> rowsOf(const std::vector<std::string>& names) const;

  // The IMU's channel names, and one wheel block's, in frame order.
  static std::vector<std::string> imuNames();
  static std::vector<std::string> wheelNames(int wheels);

  bool operator==(const ChannelLayout& o) const { return imu_ == o.imu_ && wheels_ == o.wheels_; }
  bool operator!=(const ChannelLayout& o) const { return !(*this == o); }

 private:
  bool imu_;
  int wheels_;
};

}  // namespace regolith::telemetry
