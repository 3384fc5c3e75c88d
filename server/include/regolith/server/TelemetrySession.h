#pragma once
// One telemetry stream: validates chunks, aligns IMU and joint samples onto the model's clock
// (telemetry::StreamAligner) and cuts windows along the rover's track (telemetry::StreamWindower,
// the same rule training windows follow). Classification and fusion happen in the WindowBatcher.

#include <deque>
#include <memory>
#include <optional>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/server/WindowBatcher.h"
#include "regolith/telemetry/StreamAligner.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::server {

// A window cut from the stream: what to classify, and its estimate with everything the stream
// knows (rover, index, span, position) filled in. An idle window (telemetry::IdleRule) is not
// classified: its raw samples are left empty and its estimate is complete once
// completeIdleEstimate marks it.
struct CutWindow {
  ReadyWindow window;
  v1::TerrainEstimate estimate;
  bool idle = false;
};

// Fills the classifier's part of an estimate.
void completeEstimate(const ClassifiedWindow& result, v1::TerrainEstimate& estimate);
// Marks an idle window's estimate: idle, no class, nothing fused.
void completeIdleEstimate(const ActiveModel& model, v1::TerrainEstimate& estimate);

// What one chunk may make the server do, checked before the work: each input has a bound on
// what it can expand into. Over a limit, the stream ends with RESOURCE_EXHAUSTED (or
// INVALID_ARGUMENT for implausible input) naming the limit and its server flag.
struct StreamLimits {
  // Telemetry time one chunk may add to its stream [s] (--max-chunk-span-s). With the model's
  // rate this bounds the frames a chunk is resampled into: (span + 5 s of skew) x rate + 1.
  double max_chunk_span_s = 60;
  // Windows one chunk may complete (--max-windows-per-chunk).
  int max_windows_per_chunk = 256;
  // rover_id: this many bytes at most, no control characters (--max-rover-id-bytes).
  int max_rover_id_bytes = 64;
  // A pose farther from the previous one than this speed allows (plus 0.1 m of localisation
  // noise) is refused [m/s] (--max-pose-speed).
  double max_pose_speed_m_s = 20;
  // Cells one window's footprint may cover (--max-window-cells).
  std::uint64_t max_window_cells = 4096;
};

// Timestamps beyond +-2^62 ns (146 years from the epoch) are refused: every sum of a timestamp
// and a bounded duration then stays inside int64.
inline constexpr std::int64_t kMaxAbsTimestampNs = std::int64_t{1} << 62;

// The map geometry a stream's windows fuse into, for the footprint bound.
struct FootprintModel {
  double resolution_m = 0.5;
  double radius_m = 0.75;
};

class TelemetrySession {
 public:
  explicit TelemetrySession(std::string map_frame, StreamLimits limits = {},
                            FootprintModel footprint = {});

  // Validates the whole chunk against `model`'s inputs first (InvalidArgument naming the field,
  // nothing ingested), checks what it would expand into against the limits (RESOURCE_EXHAUSTED
  // naming the limit), then ingests it and returns the windows it completed, in order.
  // A model different from the last chunk's takes over from here; when it reads other inputs
  // or another window or step, the partial window is discarded and filling starts again.
  absl::StatusOr<std::vector<CutWindow>> ingest(const v1::TelemetryChunk& chunk,
                                                std::shared_ptr<const ActiveModel> model);

  const std::string& roverId() const { return rover_id_; }

 private:
  absl::Status validate(const v1::TelemetryChunk& chunk, const ModelInputs& inputs) const;
  // RESOURCE_EXHAUSTED when the chunk, once aligned, would complete too many windows.
  absl::Status checkExpansion(const v1::TelemetryChunk& chunk) const;
  // IMU and joint streams within 5 s of each other (models that read both).
  absl::Status checkSkew(const v1::TelemetryChunk& chunk) const;
  void adopt(std::shared_ptr<const ActiveModel> model);
  absl::StatusOr<CutWindow> cutWindow();

  std::string map_frame_;
  StreamLimits limits_;
  FootprintModel footprint_;
  std::shared_ptr<const ActiveModel> model_;
  std::optional<telemetry::StreamAligner> aligner_;
  std::optional<telemetry::StreamWindower> windower_;
  std::string rover_id_;
  std::uint64_t last_sequence_ = 0;
  std::int64_t last_imu_ns_ = INT64_MIN, last_joint_ns_ = INT64_MIN, last_pose_ns_ = INT64_MIN;
  std::int64_t first_imu_ns_ = INT64_MIN, first_joint_ns_ = INT64_MIN;  // each stream's first
  // Scratch reused across chunks: one joint sample, the aligned frames, one frame's model channels.
  std::vector<float> sample_, frame_values_, selected_;
  std::vector<std::int64_t> frame_times_;
  std::deque<std::pair<std::int64_t, Eigen::Vector3d>> poses_;
  std::uint64_t window_index_ = 0;
};

}  // namespace regolith::server
