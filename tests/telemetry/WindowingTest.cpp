#include <gtest/gtest.h>

#include <vector>

#include "regolith/telemetry/Windowing.h"

namespace regolith::telemetry {
namespace {

TEST(WindowSpec, SecondsBecomeSamplesAtTheDatasetsRate) {
  WindowSpec base;
  base.stride = 2;
  auto w = windowsFromSeconds(base, 4.0, 1.0, 6.5);  // a 6.5 Hz robot
  ASSERT_TRUE(w.ok()) << w.status();
  EXPECT_EQ(w->window_samples, 13);  // round(4 s x 6.5 Hz / 2)
  EXPECT_EQ(w->step_samples, 7);     // round(6.5)
  EXPECT_EQ(w->stride, 2);
  w = windowsFromSeconds(WindowSpec{}, 4.0, 0, 100);  // the step stays as it was
  ASSERT_TRUE(w.ok());
  EXPECT_EQ(w->window_samples, 400);
  EXPECT_EQ(w->step_samples, WindowSpec{}.step_samples);
  const auto tiny = windowsFromSeconds(WindowSpec{}, 0.1, 0, 6.5);
  EXPECT_EQ(tiny.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(tiny.status().message().find("--window-s"), std::string::npos);
  EXPECT_EQ(windowsFromSeconds(WindowSpec{}, 0, 0.01, 6.5).status().code(),
            absl::StatusCode::kInvalidArgument);
}

TEST(WindowSpec, WindowsEndAtTheSpanThenEveryStep) {
  const WindowSpec spec{4, 3, 2};  // span 7
  EXPECT_EQ(spec.span(), 7);
  std::vector<std::int64_t> ends;
  for (std::int64_t n = 1; n <= 20; ++n) {
    if (spec.completesAt(n)) ends.push_back(n);
  }
  EXPECT_EQ(ends, (std::vector<std::int64_t>{7, 10, 13, 16, 19}));
}

// Two channels: channel 0 counts frames, channel 1 is 100 + the count.
std::vector<float> frame(int i) { return {static_cast<float>(i), 100.f + static_cast<float>(i)}; }

TEST(StreamWindower, CutsStrideSampledChannelMajorWindowsFromTheRing) {
  StreamWindower w(WindowSpec{3, 2, 2}, 2);  // span 5, a window every 2 frames
  std::vector<int> ended_at;
  std::vector<std::vector<float>> windows;
  for (int i = 0; i < 12; ++i) {
    const auto f = frame(i);
    if (!w.push(1000 + 10 * i, f.data())) continue;
    ended_at.push_back(i);
    std::vector<float> out(6);
    w.copyWindow(out.data());
    windows.push_back(out);
    EXPECT_EQ(w.windowStartNs(), 1000 + 10 * (i - 4));
    EXPECT_EQ(w.windowEndNs(), 1000 + 10 * i);
  }
  EXPECT_EQ(ended_at, (std::vector<int>{4, 6, 8, 10}));
  // The window ending at frame 10 spans frames 6..10 and takes 6, 8, 10, per channel.
  EXPECT_EQ(windows[3], (std::vector<float>{6, 8, 10, 106, 108, 110}));
  EXPECT_EQ(windows[0], (std::vector<float>{0, 2, 4, 100, 102, 104}));
  w.reset();
  for (int i = 0; i < 4; ++i) EXPECT_FALSE(w.push(i, frame(i).data()));
  EXPECT_TRUE(w.push(4, frame(4).data()));
}

TEST(StreamWindower, WindowsAfterCountsWhatPushesWouldComplete) {
  StreamWindower w(WindowSpec{3, 2, 2}, 2);  // span 5, step 2
  EXPECT_EQ(w.windowsAfter(4), 0u);
  EXPECT_EQ(w.windowsAfter(5), 1u);
  EXPECT_EQ(w.windowsAfter(10), 3u);  // frames 5, 7, 9
  EXPECT_EQ(w.windowsAfter(UINT64_MAX), (UINT64_MAX - 5) / 2 + 1);
  for (int i = 0; i < 6; ++i) w.push(i, frame(i).data());  // windows ended at 5; next at 7
  EXPECT_EQ(w.windowsAfter(0), 0u);
  EXPECT_EQ(w.windowsAfter(1), 1u);
  EXPECT_EQ(w.windowsAfter(4), 2u);
}

TEST(StreamWindower, FlagsAWindowThatHoldsAnIdleRun) {
  // Channel 0 is the speed: idle while |speed| < 0.5 for at least 3 frames.
  IdleRule idle;
  idle.speed_rows = {0};
  idle.threshold = 0.5;
  idle.min_frames = 3;
  StreamWindower w(WindowSpec{6, 1, 1}, 1, idle);
  // Frames 0..5 move, 6..8 stand still (a run of 3), 9.. move again.
  std::vector<bool> idle_at;
  std::vector<Timestamp> ends;
  for (int i = 0; i < 18; ++i) {
    const float speed = (i >= 6 && i <= 8) ? 0.1f : -2.f;
    if (!w.push(i, &speed)) continue;
    idle_at.push_back(w.windowIdle());
    ends.push_back(w.windowEndNs());
  }
  EXPECT_EQ(ends, (std::vector<Timestamp>{5, 6, 7, 8, 14, 15, 16, 17}));
  // Windows end at frames 5..8; the one ending at 8 holds the whole run (6..8). The run ends
  // at frame 9, where windows restart: the next ends a full span later, at 14.
  EXPECT_EQ(idle_at, (std::vector<bool>{false, false, false, true, false, false, false, false}));

  // A standstill of 2 frames is not idle.
  StreamWindower short_stop(WindowSpec{6, 1, 1}, 1, idle);
  bool any = false;
  for (int i = 0; i < 12; ++i) {
    const float speed = (i == 6 || i == 7) ? 0.f : 1.f;
    if (short_stop.push(i, &speed)) any = any || short_stop.windowIdle();
  }
  EXPECT_FALSE(any);
}

TEST(IdleRule, StandstillIsTheMeanAbsoluteSpeedUnderTheThreshold) {
  IdleRule r;
  r.speed_rows = {1, 2};
  r.threshold = 0.3;
  const float still[3] = {9.f, 0.2f, -0.3f};   // mean |speed| 0.25
  const float moving[3] = {0.f, 0.2f, -0.5f};  // 0.35
  EXPECT_TRUE(r.standstill([&](int row) { return still[row]; }));
  EXPECT_FALSE(r.standstill([&](int row) { return moving[row]; }));
  EXPECT_FALSE(IdleRule{}.standstill([&](int row) { return still[row]; }));
}

}  // namespace
}  // namespace regolith::telemetry
