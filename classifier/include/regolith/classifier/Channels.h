#pragma once
// Canonical channel names shared by the simulator's logs, the datasets and the telemetry
// stream: IMU (6) and per wheel speed / acceleration / effort (3 per wheel).

#include <string>
#include <vector>

namespace regolith::classifier {

// wx, wy, wz [rad/s], ax, ay, az [m/s^2] in the body frame.
std::vector<std::string> imuChannels();
// wheel<i>_speed [rad/s], wheel<i>_accel [rad/s^2], wheel<i>_effort [N m] for i in [0, wheels).
std::vector<std::string> jointChannels(int wheels);

}  // namespace regolith::classifier
