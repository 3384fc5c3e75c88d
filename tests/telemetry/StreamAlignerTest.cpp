#include <gtest/gtest.h>

#include "regolith/telemetry/StreamAligner.h"

namespace regolith::telemetry {
namespace {

TEST(StreamAligner, InterpolatesOntoCommonClock) {
  StreamAligner a({1, 1}, 100);  // 10 ms period
  std::vector<Timestamp> t;
  std::vector<float> f;
  for (int i = 0; i <= 10; ++i) {
    const float v = static_cast<float>(i);
    ASSERT_TRUE(a.push(0, i * 10'000'000LL, &v).ok());
  }
  // Stream 1 at 20 ms spacing, values 2x time in 10 ms units.
  for (int i = 0; i <= 5; ++i) {
    const float v = static_cast<float>(4 * i);
    ASSERT_TRUE(a.push(1, i * 20'000'000LL, &v).ok());
  }
  a.drain(t, f);
  ASSERT_EQ(t.size(), 11u);
  EXPECT_EQ(t[3], 30'000'000LL);
  EXPECT_FLOAT_EQ(f[3 * 2], 3);
  EXPECT_FLOAT_EQ(f[3 * 2 + 1], 6);  // halfway between 4 (20 ms) and 8 (40 ms)
}

TEST(StreamAligner, RejectsTimeGoingBackwards) {
  StreamAligner a({1}, 100);
  const float v = 0;
  ASSERT_TRUE(a.push(0, 100, &v).ok());
  const auto s = a.push(0, 50, &v);
  EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument);
}

TEST(StreamAligner, StopsTheClockInsteadOfOverflowing) {
  StreamAligner a({1}, 100);  // 10 ms period
  const float v = 1;
  const Timestamp near_end = INT64_MAX - 25'000'000LL;  // room for two more periods, not three
  ASSERT_TRUE(a.push(0, near_end, &v).ok());
  ASSERT_TRUE(a.push(0, INT64_MAX, &v).ok());
  EXPECT_EQ(a.framesUntil(near_end, INT64_MAX), 3u);
  std::vector<Timestamp> t;
  std::vector<float> f;
  a.drain(t, f);  // would loop for ever if t + period wrapped round
  ASSERT_EQ(t.size(), 3u);
  EXPECT_EQ(t.back(), near_end + 20'000'000LL);
  EXPECT_EQ(a.framesUntil(near_end, INT64_MAX), 0u);
  a.drain(t, f);
  EXPECT_EQ(t.size(), 3u);
}

TEST(StreamAligner, FramesUntilBoundsWhatDrainEmits) {
  StreamAligner a({1, 1}, 50);  // 20 ms period
  EXPECT_EQ(a.framesUntil(0, -1), 0u);
  EXPECT_EQ(a.framesUntil(INT64_MIN, INT64_MAX), UINT64_MAX / 20'000'000 + 1);
  const float v = 0;
  for (int i = 0; i <= 50; ++i) {
    ASSERT_TRUE(a.push(0, i * 10'000'000LL, &v).ok());
    ASSERT_TRUE(a.push(1, i * 10'000'000LL + 5, &v).ok());
  }
  const auto predicted = a.framesUntil(5, 500'000'000LL);
  std::vector<Timestamp> t;
  std::vector<float> f;
  a.drain(t, f);
  EXPECT_EQ(t.size(), predicted);
}


}  // namespace
}  // namespace regolith::telemetry
