#pragma once
// One telemetry stream: validates chunks, aligns IMU and joint samples onto the model's clock,
// cuts windows, classifies them and fuses each estimate into the map along the rover's track.

#include <deque>
#include <functional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/ModelBundle.h"
#include "regolith/classifier/StreamAligner.h"
#include "regolith/mapping/TerrainMap.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::server {

// What a model needs from a stream, derived from its bundle's input channels.
struct ModelInputs {
  int wheels = 0;  // wheel count the model reads (0: IMU only)
  bool needs_imu = false;
  bool needs_joints = false;
  std::vector<Eigen::Index> frame_rows;  // model channel c = aligned frame value frame_rows[c]

  static absl::StatusOr<ModelInputs> fromBundle(const classifier::BundleInfo& info);
};

// Fuses one window's observation into the map (durably, where the server persists it) and
// returns the cells it updated; OutOfRange when the track lies outside the map.
using FuseFn =
    std::function<absl::StatusOr<int>(const std::string& rover_id, mapping::TerrainObservation)>;

class TelemetrySession {
 public:
  TelemetrySession(const classifier::ModelBundle& bundle, const ModelInputs& inputs,
                   std::string map_frame, FuseFn fuse);

  // Validates the whole chunk first (InvalidArgument naming the field, nothing ingested), then
  // ingests it and returns the estimates of the windows it completed, in order.
  absl::StatusOr<std::vector<v1::TerrainEstimate>> ingest(const v1::TelemetryChunk& chunk);

  const std::string& roverId() const { return rover_id_; }

 private:
  absl::Status validate(const v1::TelemetryChunk& chunk) const;
  absl::StatusOr<v1::TerrainEstimate> classifyWindow();

  const classifier::ModelBundle& bundle_;
  ModelInputs inputs_;
  std::string map_frame_;
  FuseFn fuse_;
  classifier::StreamAligner aligner_;
  std::string rover_id_;
  std::uint64_t last_sequence_ = 0;
  std::int64_t last_imu_ns_ = INT64_MIN, last_joint_ns_ = INT64_MIN, last_pose_ns_ = INT64_MIN;
  std::deque<std::int64_t> frame_times_;
  std::deque<std::vector<float>> frames_;  // model channels per aligned frame
  std::deque<std::pair<std::int64_t, Eigen::Vector3d>> poses_;
  std::int64_t frames_since_window_ = 0;
  bool first_window_done_ = false;
  std::uint64_t window_index_ = 0;
};

}  // namespace regolith::server
