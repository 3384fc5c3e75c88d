#pragma once
// A simulated leg-wheel rover driving a traverse over a Site, producing proprioceptive logs at
// a fixed rate: IMU (6) and per wheel speed, acceleration and effort (3 x wheels), plus the
// pose (x_m, y_m, z_m, yaw_rad) and the ground-truth class label of every sample.
//
// Signal model (a short physical sketch, not a multibody simulation):
//  * Rimless wheels with `legs` spokes: each leg strike is an impact at a rate
//    legs * wheel_speed / (2 pi). On rock (undeformable) impacts are sharp and large and the
//    broadband vibration is strong; on sand (deformable) impacts are damped and vibration is
//    low-passed.
//  * Sand: sinkage and bulldozing raise wheel effort; slip makes the wheels turn faster than
//    the body moves (wheel speed = v / (r (1 - slip))).
//  * Each patch has a severity (rougher rock, looser sand), and across a boundary the response
//    blends from one class to the other (sharp or smooth), so classes overlap.
//  * Gravel (optional class): medium vibration, frequent small impacts, medium effort.
//  * Bedrock (optional): exposed slab, the faintest vibration, short sharp strikes, least effort.
//  * Crust (optional): cemented crust over sand, soft impacts, the most effort and high slip.
//  * The rover stops now and then (idle gaps): no vibration, wheels still, holding torque.
//  * Gravity is in the accelerometer, rotated by the slope; gyros and accelerometers carry a
//    per-log bias, a random-walk drift and white noise.

#include <cstdint>
#include <vector>

#include "regolith/sim/Site.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::sim {

struct RoverOptions {
  double rate_hz = 100;
  // The wheel encoders' and current sensors' own rate [Hz]; 0: the log rate. Slower wheel
  // channels (many robots report them at 5-20 Hz beside a 100-Hz IMU) are written on the log
  // clock holding each reading until the next, as a loader's `resample: hold` would give them.
  double wheel_rate_hz = 0;
  int wheels = 4;
  int legs = 5;  // spokes per rimless wheel
  double wheel_radius_m = 0.2;
  double track_width_m = 0.7;
  double cruise_speed_m_s = 0.5;
  double max_yaw_rate_rad_s = 0.35;
  double noise_scale = 1.0;  // multiplies all sensor noise
  // Stops (idle gaps): at a reached waypoint with this probability, and at random while
  // driving at this rate; each lasts a uniform [stop_min_s, stop_max_s].
  double stop_probability = 0.5;
  double random_stops_per_min = 0.3;
  double stop_min_s = 2;
  double stop_max_s = 6;
  std::uint64_t seed = 1;
};

// Columns of a simulated recording, in order: the telemetry frame
// (telemetry::ChannelLayout(true, wheels).names()), then these.
std::vector<std::string> poseColumns();  // x_m, y_m, z_m, yaw_rad

// Drives through `waypoints` (map metres) in order and returns the labelled recording.
// Time starts at `start_time_ns`.
telemetry::Recording simulateTraverse(const Site& site, const std::vector<Position>& waypoints,
                                      const RoverOptions& options, std::int64_t start_time_ns = 0);

// `count` random waypoints inside the site, at least `margin_m` from its edges.
std::vector<Position> randomWaypoints(const Site& site, int count, double margin_m,
                                      std::uint64_t seed);

}  // namespace regolith::sim
