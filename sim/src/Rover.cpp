#include "regolith/sim/Rover.h"

#include <algorithm>
#include <cmath>
#include <random>

#include "regolith/telemetry/ChannelLayout.h"

namespace regolith::sim {
namespace {

constexpr double kGravity = 3.71;  // [m/s^2], Mars
constexpr double kRoverMassKg = 30;

// How the ground responds, per class, at severity 1.
struct Response {
  double vibration_m_s2;    // broadband vibration std at cruise speed
  double vibration_memory;  // AR(1) coefficient: 0 white (rock), near 1 low-passed (sand)
  double impact_m_s2;       // leg-strike amplitude
  double impact_tau_s;      // leg-strike decay
  double effort_nm;         // rolling resistance torque per wheel
  double slip;              // longitudinal slip ratio
};

Response rockResponse(double severity) {
  return {0.9 * severity, 0.2, 2.5 * severity, 0.02, 1.6 + 0.2 * severity, 0.03};
}
Response sandResponse(double severity) {
  return {0.35 * severity, 0.85, 0.9 * severity, 0.06, 2.4 * severity, 0.05 + 0.12 * severity};
}
Response gravelResponse(double severity) {
  return {0.6 * severity, 0.5, 1.4 * severity, 0.03, 2.0, 0.06};
}
// Exposed slab: the faintest vibration of all, short sharp leg strikes, the least effort and
// almost no slip.
Response bedrockResponse(double severity) {
  return {0.2 * severity, 0.1, 1.8 * severity, 0.012, 1.3, 0.01};
}
// A cemented crust over sand: the wheels break through it, so impacts are soft but the effort
// is the highest and the slip high.
Response crustResponse(double severity) {
  return {0.45 * severity, 0.65, 1.1 * severity, 0.045, 2.9 * severity, 0.08 + 0.1 * severity};
}

Response blend(const Response& a, const Response& b, double u) {
  const auto mix = [u](double x, double y) { return (1 - u) * x + u * y; };
  return {mix(a.vibration_m_s2, b.vibration_m_s2), mix(a.vibration_memory, b.vibration_memory),
          mix(a.impact_m_s2, b.impact_m_s2),       mix(a.impact_tau_s, b.impact_tau_s),
          mix(a.effort_nm, b.effort_nm),           mix(a.slip, b.slip)};
}

// The ground's response where the rover is: gravel, bedrock and crust as such, rock and sand
// blended by how sand-like the spot is (boundaries are not step changes in the signal).
Response responseAt(const Site& site, const Position& p) {
  const double severity = site.severityAt(p);
  switch (site.terrainAt(p)) {
    case Site::kGravel:
      return gravelResponse(severity);
    case Site::kBedrock:
      return bedrockResponse(severity);
    case Site::kCrust:
      return crustResponse(severity);
    default:
      return blend(rockResponse(severity), sandResponse(severity), site.sandinessAt(p));
  }
}

double wrapAngle(double a) { return std::atan2(std::sin(a), std::cos(a)); }

// One traverse, sample by sample: the motion towards the waypoints (with stops), the ground's
// response under the rover, and the IMU and wheel readings it produces. The random draws
// happen in one fixed order, so a seed gives the same log.
class Traverse {
 public:
  Traverse(const Site& site, const std::vector<Position>& waypoints, const RoverOptions& o)
      : site_(site),
        waypoints_(waypoints),
        o_(o),
        rng_(o.seed),
        dt_(1.0 / o.rate_hz),
        ns_(o.noise_scale),
        prev_omega_(o.wheels, 0.0),
        accel_filtered_(o.wheels, 0.0) {
    // Per-log sensor biases.
    for (int k = 0; k < 3; ++k)
      gyro_bias_[k] = 0.003 * ns_ * n01_(rng_), acc_bias_[k] = 0.03 * ns_ * n01_(rng_);
    pos_ = waypoints.front();
    yaw_ = std::atan2(waypoints[1].y() - pos_.y(), waypoints[1].x() - pos_.x());
  }

  bool done() const { return target_ >= waypoints_.size(); }

  // Within a metre of the current waypoint: it is reached (perhaps with a stop to follow) and
  // this step yields no sample.
  bool reachedWaypoint() {
    if ((waypoints_[target_] - pos_).norm() >= 1.0) return false;
    ++target_;
    if (target_ < waypoints_.size() && u01_(rng_) < o_.stop_probability) stop_left_s_ = stopFor();
    return true;
  }

  // Steering and speed: turn towards the waypoint, slow down for sharp turns and on sand; stop
  // now and then. `t_s`: time since the start [s].
  void drive(double t_s) {
    const Position to = waypoints_[target_] - pos_;
    if (stop_left_s_ <= 0 && u01_(rng_) < o_.random_stops_per_min * dt_ / 60.0)
      stop_left_s_ = stopFor();
    const bool stopped = stop_left_s_ > 0;
    if (stopped) stop_left_s_ -= dt_;
    const double heading_error = wrapAngle(std::atan2(to.y(), to.x()) - yaw_);
    yaw_rate_ =
        stopped ? 0.0
                : std::clamp(1.5 * heading_error, -o_.max_yaw_rate_rad_s, o_.max_yaw_rate_rad_s);
    cls_ = site_.classAt(pos_);
    const int kind = site_.terrainAt(pos_);
    resp_ = responseAt(site_, pos_);
    const double v_target = o_.cruise_speed_m_s * (0.85 + 0.15 * std::sin(t_s / 17.0)) *
                            (kind == Site::kSand    ? 0.8
                             : kind == Site::kCrust ? 0.9
                                                    : 1.0) *
                            (std::abs(heading_error) > 0.8 ? 0.4 : 1.0) * (stopped ? 0.0 : 1.0);
    v_ += std::clamp(v_target - v_, -0.5 * dt_, 0.5 * dt_);
    yaw_ = wrapAngle(yaw_ + yaw_rate_ * dt_);
    const Position dir(std::cos(yaw_), std::sin(yaw_)), left(-std::sin(yaw_), std::cos(yaw_));
    pos_ += v_ * dt_ * dir;
    z_ = site_.elevationAt(pos_);
    pitch_ = std::atan(site_.elevationAt(pos_ + 0.5 * dir) - site_.elevationAt(pos_ - 0.5 * dir));
    roll_ = std::atan(site_.elevationAt(pos_ + 0.5 * left) - site_.elevationAt(pos_ - 0.5 * left));
  }

  // Ground response: vibration grows with speed; leg strikes at legs * wheel rate.
  void shake() {
    speed_factor_ = v_ / o_.cruise_speed_m_s;
    const double b = std::sqrt(1 - resp_.vibration_memory * resp_.vibration_memory);
    for (double& x : vib_)
      x = resp_.vibration_memory * x + b * resp_.vibration_m_s2 * speed_factor_ * n01_(rng_);
    const double omega_body = v_ / o_.wheel_radius_m;
    leg_phase_ += o_.legs * omega_body * dt_;
    impulse_ *= std::exp(-dt_ / resp_.impact_tau_s);
    if (leg_phase_ >= 2 * M_PI) {
      leg_phase_ -= 2 * M_PI;
      impulse_ += resp_.impact_m_s2 * (0.8 + 0.4 * std::abs(n01_(rng_)) / 2);
    }
    for (double& d : acc_drift_) d += 0.0005 * ns_ * n01_(rng_) * std::sqrt(dt_);
  }

  // Angular velocity x, y, z [rad/s] and linear acceleration x, y, z [m/s^2].
  void imu(std::vector<float>& row) {
    const double dv = (v_ - prev_v_) / dt_;
    prev_v_ = v_;
    row.push_back(static_cast<float>(0.3 * vib_[0] + gyro_bias_[0] + noise(0.01)));
    row.push_back(static_cast<float>(0.3 * vib_[1] + 0.3 * impulse_ + gyro_bias_[1] + noise(0.01)));
    row.push_back(static_cast<float>(yaw_rate_ + 0.05 * vib_[2] + gyro_bias_[2] + noise(0.01)));
    row.push_back(static_cast<float>(dv + kGravity * std::sin(pitch_) + vib_[0] + acc_bias_[0] +
                                     acc_drift_[0] + noise(0.05)));
    row.push_back(static_cast<float>(v_ * yaw_rate_ - kGravity * std::sin(roll_) + 0.7 * vib_[1] +
                                     acc_bias_[1] + acc_drift_[1] + noise(0.05)));
    row.push_back(static_cast<float>(kGravity * std::cos(pitch_) * std::cos(roll_) + vib_[2] +
                                     impulse_ + acc_bias_[2] + acc_drift_[2] + noise(0.05)));
  }

  // Per wheel: speed [rad/s], acceleration [rad/s^2], effort [N m]; with a slower wheel clock,
  // the reading of its last tick. The wheels are simulated every sample either way, so the
  // random draws (and every other column) do not depend on the wheel rate.
  void wheels(std::vector<float>& row, double t) {
    measured_wheels_.clear();
    measureWheels(measured_wheels_);
    const bool tick = o_.wheel_rate_hz <= 0 || held_wheels_.empty() || t >= next_wheel_tick_s_;
    if (tick) {
      held_wheels_.swap(measured_wheels_);
      if (o_.wheel_rate_hz > 0) next_wheel_tick_s_ += 1.0 / o_.wheel_rate_hz;
    }
    row.insert(row.end(), held_wheels_.begin(), held_wheels_.end());
  }

  void measureWheels(std::vector<float>& row) {
    const double slope_torque =
        kRoverMassKg * kGravity * std::sin(pitch_) * o_.wheel_radius_m / o_.wheels;
    for (int w = 0; w < o_.wheels; ++w) {
      const double side = (w % 2 == 0) ? -1.0 : 1.0;  // even wheels on the left
      const double v_wheel = v_ + side * yaw_rate_ * o_.track_width_m / 2;
      const double slip = std::clamp(resp_.slip + 0.02 * n01_(rng_), 0.0, 0.6);
      const double omega =
          v_wheel / (o_.wheel_radius_m * (1 - slip)) + 0.05 * impulse_ + noise(0.02);
      accel_filtered_[w] = 0.7 * accel_filtered_[w] + 0.3 * (omega - prev_omega_[w]) / dt_;
      prev_omega_[w] = omega;
      const double effort = resp_.effort_nm * (0.7 + 0.3 * speed_factor_) + slope_torque +
                            0.15 * impulse_ + noise(0.1);
      row.push_back(static_cast<float>(omega));
      row.push_back(static_cast<float>(accel_filtered_[w]));
      row.push_back(static_cast<float>(effort));
    }
  }

  // x, y, z [m] and yaw [rad] in the site frame.
  void pose(std::vector<float>& row) const {
    row.push_back(static_cast<float>(pos_.x()));
    row.push_back(static_cast<float>(pos_.y()));
    row.push_back(static_cast<float>(z_));
    row.push_back(static_cast<float>(yaw_));
  }

  int terrainClass() const { return cls_; }

 private:
  double stopFor() { return o_.stop_min_s + u01_(rng_) * (o_.stop_max_s - o_.stop_min_s); }
  double noise(double scale) { return scale * ns_ * n01_(rng_); }

  const Site& site_;
  const std::vector<Position>& waypoints_;
  const RoverOptions& o_;
  std::mt19937_64 rng_;
  std::normal_distribution<double> n01_{0, 1};
  std::uniform_real_distribution<double> u01_{0, 1};
  const double dt_, ns_;
  double gyro_bias_[3], acc_bias_[3], acc_drift_[3] = {0, 0, 0};
  Position pos_;
  double yaw_ = 0, v_ = 0, yaw_rate_ = 0, prev_v_ = 0;
  double vib_[3] = {0, 0, 0};
  double impulse_ = 0, leg_phase_ = 0, speed_factor_ = 0;
  std::vector<double> prev_omega_, accel_filtered_;
  std::vector<float> held_wheels_;      // the wheel clock's last reading
  std::vector<float> measured_wheels_;  // this sample's, reused
  double next_wheel_tick_s_ = 0;
  std::size_t target_ = 1;
  double stop_left_s_ = 0;  // > 0 while stopped
  // This step's ground and attitude.
  int cls_ = 0;
  Response resp_{};
  double z_ = 0, pitch_ = 0, roll_ = 0;
};

}  // namespace

std::vector<std::string> poseColumns() { return {"x_m", "y_m", "z_m", "yaw_rad"}; }

std::vector<Position> randomWaypoints(const Site& site, int count, double margin_m,
                                      std::uint64_t seed) {
  std::mt19937_64 rng(seed);
  const auto& g = site.geometry();
  std::uniform_real_distribution<double> ux(g.origin_m.x() + margin_m, g.max_m().x() - margin_m);
  std::uniform_real_distribution<double> uy(g.origin_m.y() + margin_m, g.max_m().y() - margin_m);
  std::vector<Position> out;
  for (int i = 0; i < count; ++i) out.emplace_back(ux(rng), uy(rng));
  return out;
}

telemetry::Recording simulateTraverse(const Site& site, const std::vector<Position>& waypoints,
                                      const RoverOptions& o, std::int64_t start_time_ns) {
  telemetry::Recording rec;
  rec.name = "traverse";
  rec.columns = telemetry::ChannelLayout(true, o.wheels).names();
  for (auto& c : poseColumns()) rec.columns.push_back(c);
  if (waypoints.size() < 2) return rec;
  Traverse traverse(site, waypoints, o);
  const double dt = 1.0 / o.rate_hz;
  const auto max_samples = static_cast<std::size_t>(3600 * o.rate_hz);
  std::vector<std::vector<float>> rows;
  for (std::size_t step = 0; !traverse.done() && step < max_samples; ++step) {
    if (traverse.reachedWaypoint()) continue;
    traverse.drive(static_cast<double>(rows.size()) * dt);
    traverse.shake();
    std::vector<float> row;
    row.reserve(rec.columns.size());
    traverse.imu(row);
    traverse.wheels(row, static_cast<double>(rows.size()) * dt);
    traverse.pose(row);
    rows.push_back(std::move(row));
    rec.time_ns.push_back(start_time_ns +
                          static_cast<std::int64_t>(std::llround(
                              static_cast<double>(rec.time_ns.size()) * 1e9 / o.rate_hz)));
    rec.labels.push_back(traverse.terrainClass());
  }
  rec.values.resize(static_cast<Eigen::Index>(rec.columns.size()),
                    static_cast<Eigen::Index>(rows.size()));
  for (std::size_t i = 0; i < rows.size(); ++i) {
    for (std::size_t c = 0; c < rows[i].size(); ++c) {
      rec.values(static_cast<Eigen::Index>(c), static_cast<Eigen::Index>(i)) = rows[i][c];
    }
  }
  return rec;
}

}  // namespace regolith::sim
