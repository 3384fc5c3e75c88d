#pragma once
// How far each channel's level moves between runs over one terrain: the scale of the per-window
// channel offsets that training adds with TrainOptions::augment_offsets "measured".

#include <vector>

#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {

// Per channel, the pooled within-class standard deviation of the recordings' channel means in
// `batch` [normalised units]. A recording's mean is over every sample of its windows of one
// class; the deviations of a class's recording means from their mean are pooled over the
// classes with (recordings - 1) degrees of freedom each. A channel whose level tells terrains
// apart but holds within one gets a small spread; one whose level a sensor's bias, a tyre or
// the day moves from log to log gets that spread -- the shift a new drive brings.
// Recordings unknown (WindowBatch::recordings empty): the split units stand in for them, and
// without those each window is its own. Zeros for every channel when no class has two.
std::vector<double> withinClassLevelSpread(const WindowBatch& batch);

}  // namespace regolith::classifier
