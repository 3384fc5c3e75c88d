#include "regolith/api/Telemetry.h"

#include <algorithm>

namespace regolith::api {

absl::StatusOr<std::vector<v1::TelemetryChunk>> chunksFromRecording(const telemetry::Recording& log,
                                                                    const std::string& rover_id,
                                                                    int wheels, int chunk_samples) {
  if (chunk_samples < 1) return absl::InvalidArgumentError("chunk_samples must be >= 1");
  // The log's rows of the telemetry frame's channels, in frame order.
  const telemetry::ChannelLayout layout(true, wheels);
  auto rows = log.columnIndices(layout.names());
  if (!rows.ok()) return rows.status();
  const auto imu = [&](int axis) { return (*rows)[layout.imuOffset() + axis]; };
  const auto wheel = [&](int w, int q) { return (*rows)[layout.wheelOffset(w) + q]; };
  auto pose = log.columnIndices({"x_m", "y_m", "z_m", "yaw_rad"});
  if (!pose.ok()) return pose.status();
  std::vector<v1::TelemetryChunk> chunks;
  const auto& v = log.values;
  for (Eigen::Index begin = 0; begin < log.sampleCount(); begin += chunk_samples) {
    v1::TelemetryChunk chunk;
    if (chunks.empty()) chunk.set_rover_id(rover_id);
    chunk.set_sequence(chunks.size() + 1);
    const Eigen::Index end = std::min<Eigen::Index>(log.sampleCount(), begin + chunk_samples);
    for (Eigen::Index i = begin; i < end; ++i) {
      const auto t = log.time_ns[i];
      auto* s = chunk.add_imu();
      s->set_time_ns(t);
      s->set_angular_velocity_x_rad_s(v(imu(0), i));
      s->set_angular_velocity_y_rad_s(v(imu(1), i));
      s->set_angular_velocity_z_rad_s(v(imu(2), i));
      s->set_linear_acceleration_x_m_s2(v(imu(3), i));
      s->set_linear_acceleration_y_m_s2(v(imu(4), i));
      s->set_linear_acceleration_z_m_s2(v(imu(5), i));
      auto* j = chunk.add_joints();
      j->set_time_ns(t);
      for (int w = 0; w < wheels; ++w) {
        auto* ws = j->add_wheels();
        ws->set_speed_rad_s(v(wheel(w, 0), i));
        ws->set_acceleration_rad_s2(v(wheel(w, 1), i));
        ws->set_effort_nm(v(wheel(w, 2), i));
      }
      auto* p = chunk.add_poses();
      p->set_time_ns(t);
      p->set_x_m(v((*pose)[0], i));
      p->set_y_m(v((*pose)[1], i));
      p->set_z_m(v((*pose)[2], i));
      p->set_yaw_rad(v((*pose)[3], i));
    }
    chunks.push_back(std::move(chunk));
  }
  return chunks;
}

void imuValues(const v1::ImuSample& s, float* out) {
  const double v[telemetry::ChannelLayout::kImuChannels] = {
      s.angular_velocity_x_rad_s(),   s.angular_velocity_y_rad_s(),
      s.angular_velocity_z_rad_s(),   s.linear_acceleration_x_m_s2(),
      s.linear_acceleration_y_m_s2(), s.linear_acceleration_z_m_s2()};
  for (int i = 0; i < telemetry::ChannelLayout::kImuChannels; ++i)
    out[i] = static_cast<float>(v[i]);
}

void wheelValues(const v1::JointSample& s, int wheels, float* out) {
  for (int w = 0; w < wheels; ++w) {
    float* wheel = out + telemetry::ChannelLayout::kChannelsPerWheel * w;
    wheel[0] = static_cast<float>(s.wheels(w).speed_rad_s());
    wheel[1] = static_cast<float>(s.wheels(w).acceleration_rad_s2());
    wheel[2] = static_cast<float>(s.wheels(w).effort_nm());
  }
}

}  // namespace regolith::api
