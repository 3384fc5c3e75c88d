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

Response rockResponse(double severity) { return {0.9 * severity, 0.2, 2.5 * severity, 0.02, 1.6 + 0.2 * severity, 0.03}; }
Response sandResponse(double severity) {
  return {0.35 * severity, 0.85, 0.9 * severity, 0.06, 2.4 * severity, 0.05 + 0.12 * severity};
}
Response gravelResponse(double severity) { return {0.6 * severity, 0.5, 1.4 * severity, 0.03, 2.0, 0.06}; }

Response blend(const Response& a, const Response& b, double u) {
  const auto mix = [u](double x, double y) { return (1 - u) * x + u * y; };
  return {mix(a.vibration_m_s2, b.vibration_m_s2), mix(a.vibration_memory, b.vibration_memory),
          mix(a.impact_m_s2, b.impact_m_s2),       mix(a.impact_tau_s, b.impact_tau_s),
          mix(a.effort_nm, b.effort_nm),           mix(a.slip, b.slip)};
}

// The ground's response where the rover is: gravel as such, rock and sand blended by how
// sand-like the spot is (boundaries are not step changes in the signal).
Response responseAt(const Site& site, const Position& p) {
  const double severity = site.severityAt(p);
  if (site.classAt(p) == Site::kGravel) return gravelResponse(severity);
  return blend(rockResponse(severity), sandResponse(severity), site.sandinessAt(p));
}

double wrapAngle(double a) { return std::atan2(std::sin(a), std::cos(a)); }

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

  std::mt19937_64 rng(o.seed);
  std::normal_distribution<double> n01(0, 1);
  const double dt = 1.0 / o.rate_hz;
  const double ns = o.noise_scale;
  // Per-log sensor biases.
  double gyro_bias[3], acc_bias[3];
  for (int k = 0; k < 3; ++k)
    gyro_bias[k] = 0.003 * ns * n01(rng), acc_bias[k] = 0.03 * ns * n01(rng);
  double acc_drift[3] = {0, 0, 0};

  Position pos = waypoints.front();
  double yaw = std::atan2(waypoints[1].y() - pos.y(), waypoints[1].x() - pos.x());
  double v = 0, yaw_rate = 0, prev_v = 0;
  double vib[3] = {0, 0, 0};
  double impulse = 0, leg_phase = 0;
  std::vector<double> prev_omega(o.wheels, 0.0), accel_filtered(o.wheels, 0.0);
  std::size_t target = 1;
  std::uniform_real_distribution<double> u01(0, 1);
  double stop_left_s = 0;  // > 0 while stopped
  const auto stopFor = [&] { return o.stop_min_s + u01(rng) * (o.stop_max_s - o.stop_min_s); };
  const auto max_samples = static_cast<std::size_t>(3600 * o.rate_hz);
  std::vector<std::vector<float>> rows;
  for (std::size_t step = 0; target < waypoints.size() && step < max_samples; ++step) {
    const Position to = waypoints[target] - pos;
    if (to.norm() < 1.0) {
      ++target;
      if (target < waypoints.size() && u01(rng) < o.stop_probability) stop_left_s = stopFor();
      continue;
    }
    if (stop_left_s <= 0 && u01(rng) < o.random_stops_per_min * dt / 60.0) stop_left_s = stopFor();
    const bool stopped = stop_left_s > 0;
    if (stopped) stop_left_s -= dt;
    // Steering and speed: turn towards the waypoint, slow down for sharp turns and on sand.
    const double heading_error = wrapAngle(std::atan2(to.y(), to.x()) - yaw);
    yaw_rate = stopped ? 0.0 : std::clamp(1.5 * heading_error, -o.max_yaw_rate_rad_s, o.max_yaw_rate_rad_s);
    const int cls = site.classAt(pos);
    const Response resp = responseAt(site, pos);
    const double t_s = static_cast<double>(rows.size()) * dt;
    const double v_target = o.cruise_speed_m_s * (0.85 + 0.15 * std::sin(t_s / 17.0)) *
                            (cls == Site::kSand ? 0.8 : 1.0) *
                            (std::abs(heading_error) > 0.8 ? 0.4 : 1.0) * (stopped ? 0.0 : 1.0);
    v += std::clamp(v_target - v, -0.5 * dt, 0.5 * dt);
    yaw = wrapAngle(yaw + yaw_rate * dt);
    const Position dir(std::cos(yaw), std::sin(yaw)), left(-std::sin(yaw), std::cos(yaw));
    pos += v * dt * dir;
    const double z = site.elevationAt(pos);
    const double pitch =
        std::atan(site.elevationAt(pos + 0.5 * dir) - site.elevationAt(pos - 0.5 * dir));
    const double roll =
        std::atan(site.elevationAt(pos + 0.5 * left) - site.elevationAt(pos - 0.5 * left));

    // Ground response: vibration grows with speed; leg strikes at legs * wheel rate.
    const double speed_factor = v / o.cruise_speed_m_s;
    const double b = std::sqrt(1 - resp.vibration_memory * resp.vibration_memory);
    for (double& x : vib)
      x = resp.vibration_memory * x + b * resp.vibration_m_s2 * speed_factor * n01(rng);
    const double omega_body = v / o.wheel_radius_m;
    leg_phase += o.legs * omega_body * dt;
    impulse *= std::exp(-dt / resp.impact_tau_s);
    if (leg_phase >= 2 * M_PI) {
      leg_phase -= 2 * M_PI;
      impulse += resp.impact_m_s2 * (0.8 + 0.4 * std::abs(n01(rng)) / 2);
    }
    for (double& d : acc_drift) d += 0.0005 * ns * n01(rng) * std::sqrt(dt);

    std::vector<float> row;
    row.reserve(rec.columns.size());
    const double dv = (v - prev_v) / dt;
    prev_v = v;
    row.push_back(static_cast<float>(0.3 * vib[0] + gyro_bias[0] + 0.01 * ns * n01(rng)));
    row.push_back(
        static_cast<float>(0.3 * vib[1] + 0.3 * impulse + gyro_bias[1] + 0.01 * ns * n01(rng)));
    row.push_back(
        static_cast<float>(yaw_rate + 0.05 * vib[2] + gyro_bias[2] + 0.01 * ns * n01(rng)));
    row.push_back(static_cast<float>(dv + kGravity * std::sin(pitch) + vib[0] + acc_bias[0] +
                                     acc_drift[0] + 0.05 * ns * n01(rng)));
    row.push_back(static_cast<float>(v * yaw_rate - kGravity * std::sin(roll) + 0.7 * vib[1] +
                                     acc_bias[1] + acc_drift[1] + 0.05 * ns * n01(rng)));
    row.push_back(static_cast<float>(kGravity * std::cos(pitch) * std::cos(roll) + vib[2] +
                                     impulse + acc_bias[2] + acc_drift[2] + 0.05 * ns * n01(rng)));
    const double slope_torque =
        kRoverMassKg * kGravity * std::sin(pitch) * o.wheel_radius_m / o.wheels;
    for (int w = 0; w < o.wheels; ++w) {
      const double side = (w % 2 == 0) ? -1.0 : 1.0;  // even wheels on the left
      const double v_wheel = v + side * yaw_rate * o.track_width_m / 2;
      const double slip = std::clamp(resp.slip + 0.02 * n01(rng), 0.0, 0.6);
      const double omega =
          v_wheel / (o.wheel_radius_m * (1 - slip)) + 0.05 * impulse + 0.02 * ns * n01(rng);
      accel_filtered[w] = 0.7 * accel_filtered[w] + 0.3 * (omega - prev_omega[w]) / dt;
      prev_omega[w] = omega;
      const double effort = resp.effort_nm * (0.7 + 0.3 * speed_factor) + slope_torque +
                            0.15 * impulse + 0.1 * ns * n01(rng);
      row.push_back(static_cast<float>(omega));
      row.push_back(static_cast<float>(accel_filtered[w]));
      row.push_back(static_cast<float>(effort));
    }
    row.push_back(static_cast<float>(pos.x()));
    row.push_back(static_cast<float>(pos.y()));
    row.push_back(static_cast<float>(z));
    row.push_back(static_cast<float>(yaw));
    rows.push_back(std::move(row));
    rec.time_ns.push_back(start_time_ns +
                          static_cast<std::int64_t>(std::llround(
                              static_cast<double>(rec.time_ns.size()) * 1e9 / o.rate_hz)));
    rec.labels.push_back(cls);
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
