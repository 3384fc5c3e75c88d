#pragma once
// Telemetry on the wire: a log's samples into TelemetryChunk messages (what a rover or a replay
// sends) and a chunk's samples back into the telemetry frame's order (what the server aligns),
// both through telemetry::ChannelLayout, so the two directions cannot disagree.

#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/telemetry/ChannelLayout.h"
#include "regolith/telemetry/Recording.h"
#include "regolith/v1/terrain_advisor.pb.h"

namespace regolith::api {

// Splits a recording holding IMU, wheel and pose columns (the simulator's layout) into
// telemetry chunks of `chunk_samples` samples each. NotFound names a missing column.
absl::StatusOr<std::vector<v1::TelemetryChunk>> chunksFromRecording(const telemetry::Recording& log,
                                                                    const std::string& rover_id,
                                                                    int wheels, int chunk_samples);

// One IMU sample's ChannelLayout::kImuChannels values, in the layout's order.
void imuValues(const v1::ImuSample& sample, float* out);
// One joint sample's values for `wheels` wheels (speed, acceleration, effort per wheel), in the
// layout's order. The sample must hold that many wheels (the server validates it first).
void wheelValues(const v1::JointSample& sample, int wheels, float* out);

}  // namespace regolith::api
