#include <gtest/gtest.h>

#include <cmath>
#include <map>
#include <set>

#include "regolith/classifier/ChannelLevels.h"
#include "regolith/classifier/Normalizer.h"
#include "regolith/classifier/Split.h"
#include "regolith/classifier/Windowing.h"

namespace regolith::classifier {
namespace {

telemetry::Recording ramp(int samples, int channels, std::vector<std::int32_t> labels) {
  telemetry::Recording r;
  r.name = "ramp";
  for (int c = 0; c < channels; ++c) r.columns.push_back("c" + std::to_string(c));
  r.values.resize(channels, samples);
  for (int i = 0; i < samples; ++i) {
    r.time_ns.push_back(i * 10'000'000LL);
    for (int c = 0; c < channels; ++c) r.values(c, i) = static_cast<float>(100 * c + i);
  }
  r.labels = std::move(labels);
  return r;
}

TEST(Windowing, SlidesWithStepAndDropsMixedWindows) {
  std::vector<std::int32_t> labels(100, 0);
  for (int i = 50; i < 100; ++i) labels[i] = 1;
  const auto rec = ramp(100, 2, labels);
  std::size_t dropped = 0;
  const auto w = slidingWindows(rec, 0, {20, 10}, 0, rec.sampleCount(), &dropped);
  // Starts 0..80 step 10 = 9 windows; the ones at 40 (40..59) straddle the label change.
  ASSERT_EQ(w.size() + dropped, 9u);
  EXPECT_EQ(dropped, 1u);
  EXPECT_EQ(w.front().start, 0);
  EXPECT_EQ(w.front().label, 0);
  EXPECT_EQ(w.back().start, 80);
  EXPECT_EQ(w.back().label, 1);
}

TEST(Windowing, GatherCopiesChannelMajorWindows) {
  const auto rec = ramp(50, 3, std::vector<std::int32_t>(50, 0));
  const auto batch = gatherWindows({rec}, {{0, 5, 0}}, {2, 0}, telemetry::WindowSpec{4, 1});
  ASSERT_EQ(batch.count, 1);
  ASSERT_EQ(batch.channels, 2);
  // Channel 0 of the batch is column 2 (200 + t), channel 1 is column 0 (t).
  EXPECT_FLOAT_EQ(batch.data[0], 205);
  EXPECT_FLOAT_EQ(batch.data[3], 208);
  EXPECT_FLOAT_EQ(batch.data[4], 5);
}

// Channel 0's level = its class's level + the unit's own offset (a sensor bias per run) + a
// ramp that averages out; channel 1's level is its class's alone. Class 0's units sit at
// -1, 0, +1 and class 1's at -2, 0, +2, so the pooled variance is (2 + 8) / (2 + 2).
TEST(ChannelLevels, WithinClassSpreadPoolsTheUnitsDeviations) {
  WindowBatch b;
  b.channels = 2;
  b.window = 4;
  const float unit_offset[2][3] = {{-1, 0, 1}, {-2, 0, 2}};
  for (int label = 0; label < 2; ++label) {
    for (int u = 0; u < 3; ++u) {
      for (int copy = 0; copy < 2; ++copy) {  // two windows per unit
        for (int t = 0; t < 4; ++t)
          b.data.push_back(5.0f * label + unit_offset[label][u] + (t - 1.5f) * (copy + 1));
        for (int t = 0; t < 4; ++t) b.data.push_back(3.0f * label);
        b.labels.push_back(label);
        b.units.push_back(10 * label + u);
        ++b.count;
      }
    }
  }
  auto spread = withinClassLevelSpread(b);
  ASSERT_EQ(spread.size(), 2u);
  EXPECT_NEAR(spread[0], std::sqrt(10.0 / 4.0), 1e-6);
  EXPECT_NEAR(spread[1], 0.0, 1e-9) << "a level that tells classes apart is not a nuisance";

  // Every window of a class in one unit: no unit-to-unit variation to measure.
  auto one_unit = b;
  for (std::size_t i = 0; i < one_unit.units.size(); ++i) one_unit.units[i] = one_unit.labels[i];
  EXPECT_EQ(withinClassLevelSpread(one_unit), std::vector<double>(2, 0.0));
  // Units unknown: each window is its own, and a unit's two copies have the same mean.
  auto unknown = b;
  unknown.units.clear();
  spread = withinClassLevelSpread(unknown);
  EXPECT_NEAR(spread[0], std::sqrt(20.0 / 10.0), 1e-6);
  // Recordings known: they group the windows, whatever the units. Units 0-1 of each class are
  // one recording (mean -0.5 for class 0, -1 for class 1) and unit 2 another (+1, +2).
  auto recorded = b;
  for (std::size_t i = 0; i < recorded.units.size(); ++i)
    recorded.recordings.push_back(recorded.units[i] % 10 < 2 ? 0 : 1);
  spread = withinClassLevelSpread(recorded);
  EXPECT_NEAR(spread[0], std::sqrt((2 * 0.75 * 0.75 + 2 * 1.5 * 1.5) / 2.0), 1e-6);
  EXPECT_NEAR(spread[1], 0.0, 1e-9);
}

TEST(Normalizer, FitsMeanAndStdPerChannel) {
  WindowBatch b;
  b.count = 2, b.channels = 2, b.window = 2;
  b.data = {1, 3, 10, 10, 5, 7, 10, 10};  // channel 0: 1 3 5 7; channel 1 constant
  b.labels = {0, 0};
  const auto n = Normalizer::fit(b);
  EXPECT_FLOAT_EQ(n.mean()[0], 4);
  EXPECT_NEAR(n.stddev()[0], std::sqrt(5.0), 1e-5);
  EXPECT_FLOAT_EQ(n.stddev()[1], 1);  // constant channel maps to 0, not inf
  n.apply(b);
  EXPECT_NEAR(b.data[0], (1 - 4) / std::sqrt(5.0), 1e-5);
  EXPECT_FLOAT_EQ(b.data[2], 0);
}

TEST(Split, NoSampleInTwoParts) {
  std::vector<telemetry::Recording> recs;
  for (int r = 0; r < 4; ++r) {
    std::vector<std::int32_t> labels(3000, r % 2);
    recs.push_back(ramp(3000, 1, labels));
  }
  SplitOptions o;
  o.block_seconds = 5;  // 500 samples at 100 Hz
  const auto split = splitWindows(recs, 100, {100, 25}, o);
  ASSERT_FALSE(split.train.empty());
  ASSERT_FALSE(split.test.empty());
  ASSERT_FALSE(split.validation.empty());
  std::set<std::pair<std::size_t, Eigen::Index>> seen;
  int part = 0;
  std::map<std::pair<std::size_t, Eigen::Index>, int> owner;
  for (const auto* windows : {&split.train, &split.validation, &split.test}) {
    for (const auto& w : *windows) {
      for (Eigen::Index i = w.start; i < w.start + 100; ++i) {
        auto [it, fresh] = owner.emplace(std::make_pair(w.recording, i), part);
        ASSERT_TRUE(fresh || it->second == part)
            << "sample " << i << " of recording " << w.recording << " is in two parts";
      }
    }
    ++part;
  }
  // Both classes appear in train and test (stratified).
  std::set<int> train_labels, test_labels;
  for (const auto& w : split.train) train_labels.insert(w.label);
  for (const auto& w : split.test) test_labels.insert(w.label);
  EXPECT_EQ(train_labels.size(), 2u);
  EXPECT_EQ(test_labels.size(), 2u);
}

}  // namespace
}  // namespace regolith::classifier

namespace regolith::classifier {
namespace {

telemetry::Recording labelled(const std::string& source, int samples, std::int32_t label) {
  telemetry::Recording r;
  r.name = r.source = source;
  r.columns = {"c0"};
  r.values.resize(1, samples);
  for (int i = 0; i < samples; ++i) {
    r.time_ns.push_back(i * 10'000'000LL);
    r.values(0, i) = static_cast<float>(i);
  }
  r.labels.assign(static_cast<std::size_t>(samples), label);
  return r;
}

TEST(Windowing, SubsamplingTakesEveryStrideThSampleOverTheSpan) {
  const telemetry::WindowSpec spec{4, 10, 8};  // 4 inputs, every 8th sample: spans 25 samples
  EXPECT_EQ(spec.span(), 25);
  const auto rec = labelled("r", 60, 0);
  const auto w = slidingWindows(rec, 0, spec, 0, rec.sampleCount());
  ASSERT_EQ(w.size(), 4u);  // starts 0, 10, 20, 30 (30 + 25 <= 60)
  const auto batch = gatherWindows({rec}, {w[1]}, {0}, spec);
  EXPECT_EQ(batch.window, 4);
  EXPECT_EQ(std::vector<float>(batch.data.begin(), batch.data.end()),
            (std::vector<float>{10, 18, 26, 34}));
}

TEST(Split, ByRecordingHoldsOutWholeLogs) {
  std::vector<telemetry::Recording> recs;
  for (int r = 0; r < 10; ++r) recs.push_back(labelled("log" + std::to_string(r), 2000, r % 2));
  // Two segments of one log (as idle trimming makes) must land in the same part.
  recs.push_back(labelled("log0", 1000, 0));
  SplitOptions o;
  o.by = SplitBy::kRecording;
  o.block_seconds = 5;
  const auto split = splitWindows(recs, 100, {100, 50}, o);
  std::map<std::string, std::set<int>> parts_of_source;
  int part = 0;
  for (const auto* windows : {&split.train, &split.validation, &split.test}) {
    for (const auto& w : *windows) parts_of_source[recs[w.recording].source].insert(part);
    ++part;
  }
  ASSERT_FALSE(split.test.empty());
  for (const auto& [source, parts] : parts_of_source)
    EXPECT_EQ(parts.size(), 1u) << source << " is split across parts";
}

TEST(Split, KFoldsPartitionTheBlocks) {
  std::vector<telemetry::Recording> recs;
  for (int r = 0; r < 4; ++r) recs.push_back(labelled("log" + std::to_string(r), 5000, r % 2));
  std::set<std::pair<std::size_t, Eigen::Index>> tested;
  std::size_t total_test = 0;
  for (int f = 0; f < 5; ++f) {
    SplitOptions o;
    o.folds = 5;
    o.fold = f;
    o.block_seconds = 5;
    const auto split = splitWindows(recs, 100, {100, 100}, o);
    ASSERT_FALSE(split.test.empty()) << "fold " << f;
    for (const auto& w : split.test) tested.insert({w.recording, w.start});
    total_test += split.test.size();
    // Within a fold, test windows are never also training windows.
    for (const auto& w : split.train)
      EXPECT_FALSE(std::any_of(split.test.begin(), split.test.end(), [&](const WindowRef& t) {
        return t.recording == w.recording && t.start == w.start;
      }));
  }
  // Every window is tested exactly once over the folds.
  EXPECT_EQ(tested.size(), total_test);
  EXPECT_EQ(total_test, 4u * 50u);
}

}  // namespace
}  // namespace regolith::classifier
