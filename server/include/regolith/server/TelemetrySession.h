#pragma once
// One telemetry stream: validates chunks, aligns IMU and joint samples onto the model's clock and
// cuts windows along the rover's track. Classification and fusion happen in the WindowBatcher.

#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/classifier/StreamAligner.h"
#include "regolith/server/WindowBatcher.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::server {

// A window cut from the stream: what to classify, and its estimate with everything the stream
// knows (rover, index, span, position) filled in.
struct CutWindow {
  ReadyWindow window;
  v1::TerrainEstimate estimate;
};

// Fills the classifier's part of an estimate.
void completeEstimate(const ClassifiedWindow& result, v1::TerrainEstimate& estimate);

class TelemetrySession {
 public:
  explicit TelemetrySession(std::string map_frame);

  // Validates the whole chunk against `model`'s inputs first (InvalidArgument naming the field,
  // nothing ingested), then ingests it and returns the windows it completed, in order.
  // A model different from the last chunk's takes over from here; when it reads other inputs
  // or another window, the partial window is discarded and filling starts again.
  absl::StatusOr<std::vector<CutWindow>> ingest(const v1::TelemetryChunk& chunk,
                                                std::shared_ptr<const ActiveModel> model);

  const std::string& roverId() const { return rover_id_; }

 private:
  absl::Status validate(const v1::TelemetryChunk& chunk, const ModelInputs& inputs) const;
  void adopt(std::shared_ptr<const ActiveModel> model);
  CutWindow cutWindow();

  std::string map_frame_;
  std::shared_ptr<const ActiveModel> model_;
  std::optional<classifier::StreamAligner> aligner_;
  std::string rover_id_;
  std::uint64_t last_sequence_ = 0;
  std::int64_t last_imu_ns_ = INT64_MIN, last_joint_ns_ = INT64_MIN, last_pose_ns_ = INT64_MIN;
  std::int64_t first_sample_ns_ = INT64_MIN;  // of IMU or joints, whichever came first
  std::deque<std::int64_t> frame_times_;
  std::deque<std::vector<float>> frames_;  // model channels per aligned frame
  std::deque<std::pair<std::int64_t, Eigen::Vector3d>> poses_;
  std::int64_t frames_since_window_ = 0;
  bool first_window_done_ = false;
  std::uint64_t window_index_ = 0;
};

}  // namespace regolith::server
