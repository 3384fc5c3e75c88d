// TelemetrySession's checks of a chunk before anything of it is taken in: field validation
// (validate) and what the chunk would expand into (checkExpansion), see StreamLimits.
#include <algorithm>
#include <cmath>
#include <optional>

#include "absl/strings/str_cat.h"
#include "regolith/server/TelemetrySession.h"

namespace regolith::server {
namespace {

bool finite(double v) { return std::isfinite(v); }

// A gap this long means an outage: interpolating across it would invent samples (and, for an
// absurd timestamp, billions of them).
constexpr std::int64_t kMaxSampleGapNs = 5'000'000'000;
// How far one input stream may run ahead of the other.
constexpr std::int64_t kMaxStreamSkewNs = 5'000'000'000;

// a - b without overflow (saturated): timestamps come from outside.
std::int64_t difference(std::int64_t a, std::int64_t b) {
  std::int64_t d = 0;
  if (__builtin_sub_overflow(a, b, &d)) return a > b ? INT64_MAX : INT64_MIN;
  return d;
}

std::string gapText(std::int64_t ns) {
  return ns > 1'000'000'000'000 ? absl::StrCat(ns / 1'000'000'000, " s")
                                : absl::StrCat(static_cast<double>(ns) * 1e-9, " s");
}

absl::Status invalid(const std::string& field, const std::string& what) {
  return absl::InvalidArgumentError(absl::StrCat(field, ": ", what));
}

absl::Status exhausted(const std::string& what, const std::string& flag) {
  return absl::ResourceExhaustedError(absl::StrCat(what, " (server flag ", flag, ")"));
}

absl::Status checkTime(const std::string& field, std::int64_t t) {
  if (t > kMaxAbsTimestampNs || t < -kMaxAbsTimestampNs) {
    return invalid(field, absl::StrCat(t, " ns is beyond +-2^62 ns (146 years from the epoch)"));
  }
  return absl::OkStatus();
}

// A rover id is stored with every estimate and written to logs: short, and no control bytes.
absl::Status checkRoverId(const std::string& id, int max_bytes) {
  if (static_cast<int>(id.size()) > max_bytes) {
    return exhausted(absl::StrCat("rover_id: ", id.size(), " bytes, over the limit of ", max_bytes),
                     "--max-rover-id-bytes");
  }
  for (std::size_t i = 0; i < id.size(); ++i) {
    const auto c = static_cast<unsigned char>(id[i]);
    if (c < 0x20 || c == 0x7f) {
      return invalid("rover_id", absl::StrCat("control character 0x", absl::Hex(c, absl::kZeroPad2),
                                              " at byte ", i));
    }
  }
  return absl::OkStatus();
}

// One sample's time: in range, after the previous sample of its stream, no outage between.
absl::Status checkSampleTime(const std::string& field, std::int64_t t, std::int64_t last,
                             const char* stream) {
  if (auto st = checkTime(field, t); !st.ok()) return st;
  if (t <= last) {
    return invalid(field,
                   absl::StrCat(t, " is not after the previous ", stream, " sample (", last, ")"));
  }
  if (last != INT64_MIN && difference(t, last) > kMaxSampleGapNs) {
    return invalid(field, absl::StrCat(gapText(difference(t, last)), " after the previous ", stream,
                                       " sample; start a new stream"));
  }
  return absl::OkStatus();
}

absl::Status checkImu(const v1::TelemetryChunk& chunk, std::int64_t last) {
  for (int i = 0; i < chunk.imu_size(); ++i) {
    const auto& s = chunk.imu(i);
    const std::string f = absl::StrCat("imu[", i, "]");
    if (auto st = checkSampleTime(f + ".time_ns", s.time_ns(), last, "IMU"); !st.ok()) return st;
    last = s.time_ns();
    const std::pair<const char*, double> values[] = {
        {"angular_velocity_x_rad_s", s.angular_velocity_x_rad_s()},
        {"angular_velocity_y_rad_s", s.angular_velocity_y_rad_s()},
        {"angular_velocity_z_rad_s", s.angular_velocity_z_rad_s()},
        {"linear_acceleration_x_m_s2", s.linear_acceleration_x_m_s2()},
        {"linear_acceleration_y_m_s2", s.linear_acceleration_y_m_s2()},
        {"linear_acceleration_z_m_s2", s.linear_acceleration_z_m_s2()}};
    for (const auto& [name, v] : values) {
      if (!finite(v)) return invalid(absl::StrCat(f, ".", name), "not a finite number");
    }
  }
  return absl::OkStatus();
}

absl::Status checkJoints(const v1::TelemetryChunk& chunk, std::int64_t last,
                         const ModelInputs& inputs) {
  for (int i = 0; i < chunk.joints_size(); ++i) {
    const auto& s = chunk.joints(i);
    const std::string f = absl::StrCat("joints[", i, "]");
    if (auto st = checkSampleTime(f + ".time_ns", s.time_ns(), last, "joint"); !st.ok()) return st;
    last = s.time_ns();
    if (inputs.needsJoints() && s.wheels_size() != inputs.layout.wheels()) {
      return invalid(f + ".wheels", absl::StrCat("expected ", inputs.layout.wheels(),
                                                 " wheels, got ", s.wheels_size()));
    }
    for (int w = 0; w < s.wheels_size(); ++w) {
      const auto& ws = s.wheels(w);
      if (!finite(ws.speed_rad_s()) || !finite(ws.acceleration_rad_s2()) ||
          !finite(ws.effort_nm())) {
        return invalid(absl::StrCat(f, ".wheels[", w, "]"),
                       "speed, acceleration and effort must be finite");
      }
    }
  }
  return absl::OkStatus();
}

// Poses in time order, finite, and no faster than the rover could move: a pose that jumps
// across the map would make one window's footprint cover it all.
absl::Status checkPoses(const v1::TelemetryChunk& chunk, std::int64_t last,
                        std::optional<Eigen::Vector3d> previous, double max_speed_m_s) {
  for (int i = 0; i < chunk.poses_size(); ++i) {
    const auto& p = chunk.poses(i);
    const std::string f = absl::StrCat("poses[", i, "]");
    if (auto st = checkTime(f + ".time_ns", p.time_ns()); !st.ok()) return st;
    if (p.time_ns() <= last) {
      return invalid(f + ".time_ns",
                     absl::StrCat(p.time_ns(), " is not after the previous pose (", last, ")"));
    }
    if (!finite(p.x_m()) || !finite(p.y_m()) || !finite(p.z_m()) || !finite(p.yaw_rad())) {
      return invalid(f, "x_m, y_m, z_m and yaw_rad must be finite");
    }
    const Eigen::Vector3d here(p.x_m(), p.y_m(), p.z_m());
    if (previous) {
      const double dt_s = static_cast<double>(difference(p.time_ns(), last)) * 1e-9;
      const double jump_m = (here - *previous).norm();
      if (!(jump_m <= max_speed_m_s * dt_s + 0.1)) {
        return invalid(f, absl::StrCat("jumps ", jump_m, " m in ", dt_s,
                                       " s, faster than the server's limit of ", max_speed_m_s,
                                       " m/s (--max-pose-speed); start a new stream after a "
                                       "relocalisation"));
      }
    }
    previous = here;
    last = p.time_ns();
  }
  return absl::OkStatus();
}

// Telemetry time this chunk adds after `before` (the latest sample so far; INT64_MIN for the
// stream's first data): with the model's rate it bounds the frames it resamples to.
absl::Status checkSpan(const v1::TelemetryChunk& chunk, std::int64_t before, double max_span_s) {
  std::int64_t chunk_first = INT64_MAX, chunk_last = INT64_MIN;
  if (chunk.imu_size() > 0) {
    chunk_first = std::min(chunk_first, chunk.imu(0).time_ns());
    chunk_last = std::max(chunk_last, chunk.imu(chunk.imu_size() - 1).time_ns());
  }
  if (chunk.joints_size() > 0) {
    chunk_first = std::min(chunk_first, chunk.joints(0).time_ns());
    chunk_last = std::max(chunk_last, chunk.joints(chunk.joints_size() - 1).time_ns());
  }
  if (chunk_last == INT64_MIN) return absl::OkStatus();
  const std::int64_t span_ns = difference(chunk_last, before == INT64_MIN ? chunk_first : before);
  if (static_cast<double>(span_ns) > max_span_s * 1e9) {
    return exhausted(
        absl::StrCat("chunk: adds ", gapText(span_ns), " of telemetry, over the limit of ",
                     max_span_s, " s per chunk; send shorter chunks"),
        "--max-chunk-span-s");
  }
  return absl::OkStatus();
}

}  // namespace

absl::Status TelemetrySession::validate(const v1::TelemetryChunk& chunk,
                                        const ModelInputs& inputs) const {
  if (rover_id_.empty() && chunk.rover_id().empty())
    return invalid("rover_id", "required on the first chunk");
  if (auto s = checkRoverId(chunk.rover_id(), limits_.max_rover_id_bytes); !s.ok()) return s;
  if (!rover_id_.empty() && !chunk.rover_id().empty() && chunk.rover_id() != rover_id_) {
    return invalid("rover_id",
                   absl::StrCat("changed from '", rover_id_, "' to '", chunk.rover_id(), "'"));
  }
  if (!chunk.frame().empty() && chunk.frame() != map_frame_) {
    return invalid("frame",
                   absl::StrCat("'", chunk.frame(), "' is not the map frame '", map_frame_, "'"));
  }
  if (chunk.sequence() != 0 && last_sequence_ != 0 && chunk.sequence() != last_sequence_ + 1) {
    return invalid("sequence", absl::StrCat(chunk.sequence(), " does not follow ", last_sequence_));
  }
  if (auto s = checkImu(chunk, last_imu_ns_); !s.ok()) return s;
  if (auto s = checkJoints(chunk, last_joint_ns_, inputs); !s.ok()) return s;
  std::optional<Eigen::Vector3d> previous;
  if (!poses_.empty()) previous = poses_.back().second;
  if (auto s = checkPoses(chunk, last_pose_ns_, previous, limits_.max_pose_speed_m_s); !s.ok())
    return s;
  if (auto s = checkSpan(chunk, std::max(last_imu_ns_, last_joint_ns_), limits_.max_chunk_span_s);
      !s.ok())
    return s;
  if (inputs.needsImu() && inputs.needsJoints()) return checkSkew(chunk);
  return absl::OkStatus();
}

// The streams a model reads must keep pace with each other: the aligner holds every sample of
// the stream that is ahead until the other catches up.
absl::Status TelemetrySession::checkSkew(const v1::TelemetryChunk& chunk) const {
  const std::int64_t imu =
      chunk.imu_size() > 0 ? chunk.imu(chunk.imu_size() - 1).time_ns() : last_imu_ns_;
  const std::int64_t joints =
      chunk.joints_size() > 0 ? chunk.joints(chunk.joints_size() - 1).time_ns() : last_joint_ns_;
  if (imu == INT64_MIN && joints == INT64_MIN) return absl::OkStatus();
  // The earliest first sample of the streams begun so far.
  std::int64_t start = first_imu_ns_ == INT64_MIN     ? first_joint_ns_
                       : first_joint_ns_ == INT64_MIN ? first_imu_ns_
                                                      : std::min(first_imu_ns_, first_joint_ns_);
  if (start == INT64_MIN) {  // this is the stream's first data
    start = INT64_MAX;
    if (chunk.imu_size() > 0) start = std::min(start, chunk.imu(0).time_ns());
    if (chunk.joints_size() > 0) start = std::min(start, chunk.joints(0).time_ns());
  }
  const std::int64_t a = imu == INT64_MIN ? start : imu;
  const std::int64_t b = joints == INT64_MIN ? start : joints;
  const std::int64_t skew = a > b ? difference(a, b) : difference(b, a);
  if (skew > kMaxStreamSkewNs) {
    return invalid(a > b ? "joints" : "imu",
                   absl::StrCat("lags the other stream by ", gapText(skew),
                                "; this model reads IMU and wheel states together"));
  }
  return absl::OkStatus();
}

absl::Status TelemetrySession::checkExpansion(const v1::TelemetryChunk& chunk) const {
  const ModelInputs& inputs = model_->inputs;
  // The clock runs up to the latest time every stream the model reads has reached.
  std::int64_t end = INT64_MAX, start = INT64_MIN;
  const auto reach = [&](bool needed, const auto& samples, std::int64_t last, std::int64_t first) {
    if (!needed) return;
    const std::int64_t latest = samples.empty() ? last : samples[samples.size() - 1].time_ns();
    const std::int64_t earliest = first != INT64_MIN ? first
                                  : samples.empty()  ? INT64_MIN
                                                     : samples[0].time_ns();
    end = std::min(end, latest);
    start = std::max(start, earliest);
  };
  reach(inputs.needsImu(), chunk.imu(), last_imu_ns_, first_imu_ns_);
  reach(inputs.needsJoints(), chunk.joints(), last_joint_ns_, first_joint_ns_);
  if (end == INT64_MIN || start == INT64_MIN) return absl::OkStatus();  // a stream not begun
  const std::uint64_t frames = aligner_->framesUntil(start, end);
  const std::uint64_t cut = windower_->windowsAfter(frames);
  if (cut > static_cast<std::uint64_t>(limits_.max_windows_per_chunk)) {
    return exhausted(absl::StrCat("chunk: would complete ", cut, " windows (", frames,
                                  " frames at ", aligner_->rateHz(), " Hz), over the limit of ",
                                  limits_.max_windows_per_chunk, " per chunk; send shorter chunks"),
                     "--max-windows-per-chunk");
  }
  return absl::OkStatus();
}

}  // namespace regolith::server
