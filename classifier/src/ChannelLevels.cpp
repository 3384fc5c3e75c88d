#include "regolith/classifier/ChannelLevels.h"

#include <algorithm>
#include <cmath>
#include <cstdint>
#include <map>
#include <utility>

namespace regolith::classifier {

std::vector<double> withinClassLevelSpread(const WindowBatch& batch) {
  const int channels = batch.channels;
  const auto n = static_cast<std::size_t>(batch.count);
  // A window's group: its recording, else its split unit, else itself.
  const std::vector<std::int32_t>* group_of = batch.recordings.size() == n ? &batch.recordings
                                              : batch.units.size() == n    ? &batch.units
                                                                           : nullptr;
  // (class, group) -> the sums of its windows' channel means, and its window count.
  struct Group {
    std::vector<double> sum;
    int windows = 0;
  };
  std::map<std::pair<std::int32_t, std::int32_t>, Group> groups;
  for (int i = 0; i < batch.count; ++i) {
    const std::int32_t group = group_of ? (*group_of)[static_cast<std::size_t>(i)] : i;
    auto& g = groups[{batch.labels[static_cast<std::size_t>(i)], group}];
    if (g.sum.empty()) g.sum.assign(static_cast<std::size_t>(channels), 0.0);
    const float* w = batch.window_data(i);
    for (int c = 0; c < channels; ++c) {
      double s = 0;
      for (int t = 0; t < batch.window; ++t) s += w[static_cast<std::size_t>(c) * batch.window + t];
      g.sum[static_cast<std::size_t>(c)] += s / std::max(batch.window, 1);
    }
    ++g.windows;
  }
  // Per class: its groups' means, then their squared deviations from the class's mean of them.
  std::map<std::int32_t, std::vector<std::vector<double>>> group_means;
  for (const auto& [key, g] : groups) {
    std::vector<double> mean(g.sum.size());
    for (std::size_t c = 0; c < mean.size(); ++c) mean[c] = g.sum[c] / g.windows;
    group_means[key.first].push_back(std::move(mean));
  }
  std::vector<double> squares(static_cast<std::size_t>(channels), 0.0);
  int degrees = 0;
  for (const auto& [label, means] : group_means) {
    if (means.size() < 2) continue;
    for (std::size_t c = 0; c < squares.size(); ++c) {
      double centre = 0;
      for (const auto& m : means) centre += m[c];
      centre /= static_cast<double>(means.size());
      for (const auto& m : means) squares[c] += (m[c] - centre) * (m[c] - centre);
    }
    degrees += static_cast<int>(means.size()) - 1;
  }
  std::vector<double> spread(squares.size(), 0.0);
  if (degrees == 0) return spread;
  for (std::size_t c = 0; c < spread.size(); ++c) spread[c] = std::sqrt(squares[c] / degrees);
  return spread;
}

}  // namespace regolith::classifier
