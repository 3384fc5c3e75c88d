#include "regolith/server/TelemetrySession.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "regolith/api/Telemetry.h"
#include "regolith/mapping/TerrainMap.h"

namespace regolith::server {
namespace {

constexpr std::size_t kImuStream = 0;
// Poses kept for windows still to come; older ones are of no use.
constexpr std::size_t kMaxPoses = 20'000;

}  // namespace

TelemetrySession::TelemetrySession(std::string map_frame, StreamLimits limits,
                                   FootprintModel footprint)
    : map_frame_(std::move(map_frame)), limits_(limits), footprint_(footprint) {}

void TelemetrySession::adopt(std::shared_ptr<const ActiveModel> model) {
  const auto& info = model->bundle->info();
  const bool same_windows = model_ && model_->inputs == model->inputs &&
                            model_->bundle->info().sample_rate_hz == info.sample_rate_hz &&
                            model_->bundle->info().windows == info.windows;
  if (!same_windows) {
    const ModelInputs& inputs = model->inputs;
    std::vector<int> streams;
    if (inputs.needsImu()) streams.push_back(telemetry::ChannelLayout::kImuChannels);
    if (inputs.needsJoints())
      streams.push_back(telemetry::ChannelLayout::kChannelsPerWheel * inputs.layout.wheels());
    aligner_.emplace(streams, info.sample_rate_hz);
    windower_.emplace(info.windows, static_cast<int>(inputs.frame_rows.size()), inputs.idle);
  }
  model_ = std::move(model);
}

absl::StatusOr<std::vector<CutWindow>> TelemetrySession::ingest(
    const v1::TelemetryChunk& chunk, std::shared_ptr<const ActiveModel> model) {
  if (auto s = validate(chunk, model->inputs); !s.ok()) return s;
  if (model != model_) adopt(std::move(model));
  // A refused chunk ends the stream, so adopting the model before this check loses nothing.
  if (auto s = checkExpansion(chunk); !s.ok()) return s;
  const ModelInputs& inputs = model_->inputs;
  if (rover_id_.empty()) rover_id_ = chunk.rover_id();
  if (chunk.sequence() != 0) last_sequence_ = chunk.sequence();
  for (const auto& p : chunk.poses()) {
    poses_.emplace_back(p.time_ns(), Eigen::Vector3d(p.x_m(), p.y_m(), p.z_m()));
    if (poses_.size() > kMaxPoses) poses_.pop_front();
    last_pose_ns_ = p.time_ns();
  }
  if (first_imu_ns_ == INT64_MIN && chunk.imu_size() > 0) first_imu_ns_ = chunk.imu(0).time_ns();
  if (first_joint_ns_ == INT64_MIN && chunk.joints_size() > 0)
    first_joint_ns_ = chunk.joints(0).time_ns();
  if (chunk.imu_size() > 0) last_imu_ns_ = chunk.imu(chunk.imu_size() - 1).time_ns();
  if (chunk.joints_size() > 0) last_joint_ns_ = chunk.joints(chunk.joints_size() - 1).time_ns();
  // Validation guarantees increasing times, so the aligner cannot refuse these samples. The
  // values go in the layout's order (telemetry::ChannelLayout).
  if (inputs.needsImu()) {
    float v[telemetry::ChannelLayout::kImuChannels];
    for (const auto& s : chunk.imu()) {
      api::imuValues(s, v);
      if (auto st = aligner_->push(kImuStream, s.time_ns(), v); !st.ok()) return st;
    }
  }
  if (inputs.needsJoints()) {
    const std::size_t stream = inputs.needsImu() ? 1 : 0;
    const int wheels = inputs.layout.wheels();
    sample_.resize(static_cast<std::size_t>(telemetry::ChannelLayout::kChannelsPerWheel) * wheels);
    for (const auto& s : chunk.joints()) {
      api::wheelValues(s, wheels, sample_.data());
      if (auto st = aligner_->push(stream, s.time_ns(), sample_.data()); !st.ok()) return st;
    }
  }
  frame_times_.clear();
  frame_values_.clear();
  aligner_->drain(frame_times_, frame_values_);

  const std::size_t frame_size = static_cast<std::size_t>(aligner_->frameChannels());
  selected_.resize(inputs.frame_rows.size());
  std::vector<CutWindow> cut;
  for (std::size_t f = 0; f < frame_times_.size(); ++f) {
    const float* frame = frame_values_.data() + f * frame_size;
    for (std::size_t c = 0; c < selected_.size(); ++c) selected_[c] = frame[inputs.frame_rows[c]];
    if (!windower_->push(frame_times_[f], selected_.data())) continue;
    auto window = cutWindow();
    if (!window.ok()) return window.status();
    cut.push_back(std::move(*window));
  }
  return cut;
}

absl::StatusOr<CutWindow> TelemetrySession::cutWindow() {
  const auto& info = model_->bundle->info();
  const int C = static_cast<int>(model_->inputs.frame_rows.size());
  CutWindow out;
  out.idle = windower_->windowIdle();
  if (!out.idle) {
    out.window.raw.resize(static_cast<std::size_t>(C) * info.windows.window_samples);
    windower_->copyWindow(out.window.raw.data());
  }
  const std::int64_t t0 = windower_->windowStartNs(), t1 = windower_->windowEndNs();
  out.window.model = model_;
  out.window.rover_id = rover_id_;
  out.window.observation.end_time_ns = t1;

  auto& e = out.estimate;
  e.set_rover_id(rover_id_);
  e.set_window_index(window_index_++);
  e.mutable_span()->set_start_ns(t0);
  e.mutable_span()->set_end_ns(t1);
  // The ground covered during the window: the poses inside its time span. Windows driven
  // without poses (or outside the map) still get an estimate; they just fuse nothing.
  while (!poses_.empty() && poses_.front().first < t0) poses_.pop_front();
  Eigen::Vector3d mean = Eigen::Vector3d::Zero();
  auto& track = out.window.observation.track_m;
  for (const auto& [t, p] : poses_) {
    if (t > t1) break;
    track.push_back(p);
    mean += p;
  }
  const std::uint64_t cells =
      mapping::footprintCellBound(track, footprint_.radius_m, footprint_.resolution_m);
  if (cells > limits_.max_window_cells) {
    return absl::ResourceExhaustedError(
        absl::StrCat("window ", e.window_index(), ": its track covers up to ", cells,
                     " cells, over the limit of ", limits_.max_window_cells,
                     " (server flag --max-window-cells)"));
  }
  if (!track.empty()) {
    mean /= static_cast<double>(track.size());
    e.mutable_position()->set_x_m(mean.x());
    e.mutable_position()->set_y_m(mean.y());
  }
  return out;
}

void completeEstimate(const ClassifiedWindow& result, v1::TerrainEstimate& e) {
  const auto& info = result.model->bundle->info();
  std::size_t best = 0;
  for (std::size_t k = 0; k < result.probabilities.size(); ++k) {
    e.add_class_probabilities(result.probabilities[k]);
    if (result.probabilities[k] > result.probabilities[best]) best = k;
  }
  e.set_predicted_class(static_cast<std::uint32_t>(best));
  e.set_predicted_class_name(info.class_names[best]);
  e.set_predictive_entropy_nats(result.predictive_entropy);
  e.set_mutual_information_nats(result.mutual_information);
  e.set_expected_entropy_nats(result.expected_entropy);
  e.set_mc_samples(static_cast<std::uint32_t>(result.mc_samples));
  e.set_model_id(info.model_id);
  e.set_fused_cells(static_cast<std::uint32_t>(result.fused_cells));
  e.set_novel(result.novel);
  e.set_novelty_score(result.novelty_score);
}

void completeIdleEstimate(const ActiveModel& model, v1::TerrainEstimate& e) {
  e.set_idle(true);
  e.set_model_id(model.bundle->info().model_id);
}

}  // namespace regolith::server
