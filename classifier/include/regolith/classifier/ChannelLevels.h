#pragma once
// How far each channel's level moves between runs over one terrain: the scale of the per-window
// channel offsets that training adds with TrainOptions::augment_offsets "measured".

#include <vector>

#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {

// Per channel, the pooled within-class standard deviation of the split units' channel means in
// `batch` [the batch's units: normalised samples]. A unit's mean is over every sample of its
// windows of one class; the deviations from each class's mean of its units' means are pooled
// over the classes with (units - 1) degrees of freedom each. A channel whose level differs
// between terrains but holds within one (wheel effort on a soft floor) gets a small spread; one
// whose level a sensor's bias moves from log to log gets that bias's spread.
// Units unknown (WindowBatch::units empty): each window is its own unit. Zeros for every
// channel when no class has two units.
std::vector<double> withinClassLevelSpread(const WindowBatch& batch);

}  // namespace regolith::classifier
