#include "regolith/server/TelemetrySession.h"

#include <algorithm>
#include <cmath>

#include "absl/strings/str_cat.h"
#include "regolith/classifier/Channels.h"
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
  const bool same_layout =
      model_ && model_->inputs == model->inputs &&
      model_->bundle->info().sample_rate_hz == model->bundle->info().sample_rate_hz &&
      model_->bundle->info().windows.window_samples ==
          model->bundle->info().windows.window_samples &&
      model_->bundle->info().windows.stride == model->bundle->info().windows.stride;
  if (!same_layout) {
    std::vector<int> streams;
    if (model->inputs.needs_imu) streams.push_back(6);
    if (model->inputs.needs_joints) streams.push_back(3 * model->inputs.wheels);
    aligner_.emplace(streams, model->bundle->info().sample_rate_hz);
    frames_.clear();
    frame_times_.clear();
    frames_since_window_ = 0;
    first_window_done_ = false;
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
  // Validation guarantees increasing times, so the aligner cannot refuse these samples.
  if (inputs.needs_imu) {
    for (const auto& s : chunk.imu()) {
      const float v[6] = {static_cast<float>(s.angular_velocity_x_rad_s()),
                          static_cast<float>(s.angular_velocity_y_rad_s()),
                          static_cast<float>(s.angular_velocity_z_rad_s()),
                          static_cast<float>(s.linear_acceleration_x_m_s2()),
                          static_cast<float>(s.linear_acceleration_y_m_s2()),
                          static_cast<float>(s.linear_acceleration_z_m_s2())};
      if (auto st = aligner_->push(kImuStream, s.time_ns(), v); !st.ok()) return st;
    }
  }
  if (inputs.needs_joints) {
    const std::size_t stream = inputs.needs_imu ? 1 : 0;
    std::vector<float> v(static_cast<std::size_t>(3 * inputs.wheels));
    for (const auto& s : chunk.joints()) {
      for (int w = 0; w < inputs.wheels; ++w) {
        v[3 * w] = static_cast<float>(s.wheels(w).speed_rad_s());
        v[3 * w + 1] = static_cast<float>(s.wheels(w).acceleration_rad_s2());
        v[3 * w + 2] = static_cast<float>(s.wheels(w).effort_nm());
      }
      if (auto st = aligner_->push(stream, s.time_ns(), v.data()); !st.ok()) return st;
    }
  }
  std::vector<std::int64_t> times;
  std::vector<std::vector<float>> frames;
  aligner_->drain(times, frames);

  const auto& windows = model_->bundle->info().windows;
  std::vector<CutWindow> cut;
  for (std::size_t f = 0; f < frames.size(); ++f) {
    std::vector<float> selected(inputs.frame_rows.size());
    for (std::size_t c = 0; c < selected.size(); ++c) selected[c] = frames[f][inputs.frame_rows[c]];
    frames_.push_back(std::move(selected));
    frame_times_.push_back(times[f]);
    ++frames_since_window_;
    if (static_cast<Eigen::Index>(frames_.size()) > windows.span()) {
      frames_.pop_front();
      frame_times_.pop_front();
    }
    const bool full = static_cast<Eigen::Index>(frames_.size()) == windows.span();
    if (full && (!first_window_done_ || frames_since_window_ >= windows.step_samples)) {
      auto window = cutWindow();
      if (!window.ok()) return window.status();
      cut.push_back(std::move(*window));
      first_window_done_ = true;
      frames_since_window_ = 0;
    }
  }
  return cut;
}

absl::StatusOr<CutWindow> TelemetrySession::cutWindow() {
  const auto& info = model_->bundle->info();
  const int C = static_cast<int>(model_->inputs.frame_rows.size());
  const int W = info.windows.window_samples;
  const int stride = info.windows.stride;
  CutWindow out;
  auto& raw = out.window.raw;
  raw.resize(static_cast<std::size_t>(C) * W);
  for (int t = 0; t < W; ++t) {
    for (int c = 0; c < C; ++c)
      raw[static_cast<std::size_t>(c) * W + t] = frames_[static_cast<std::size_t>(t) * stride][c];
  }
  const std::int64_t t0 = frame_times_.front(), t1 = frame_times_.back();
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

}  // namespace regolith::server
