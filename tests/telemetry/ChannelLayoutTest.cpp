#include "regolith/telemetry/ChannelLayout.h"

#include <gtest/gtest.h>

namespace regolith::telemetry {
namespace {

TEST(ChannelLayout, NamesTheFrameInOrderAndMapsBack) {
  const ChannelLayout layout(true, 2);
  const std::vector<std::string> expected = {
      "wx", "wy", "wz", "ax", "ay", "az", "wheel0_speed", "wheel0_accel", "wheel0_effort",
      "wheel1_speed", "wheel1_accel", "wheel1_effort"};
  EXPECT_EQ(layout.names(), expected);
  EXPECT_EQ(layout.size(), 12);
  for (int i = 0; i < layout.size(); ++i) EXPECT_EQ(layout.indexOf(expected[i]), i);
  EXPECT_EQ(layout.wheelOffset(1), 9);
  EXPECT_FALSE(layout.indexOf("wheel2_speed"));

  const ChannelLayout wheels_only(false, 1);
  EXPECT_EQ(wheels_only.indexOf("wheel0_effort"), 2);
  EXPECT_FALSE(wheels_only.indexOf("wx"));
}

TEST(ChannelLayout, ParsesCanonicalNamesOnly) {
  const auto speed = ChannelLayout::parse("wheel12_speed");
  ASSERT_TRUE(speed);
  EXPECT_EQ(speed->quantity, Quantity::kWheelSpeed);
  EXPECT_EQ(speed->index, 12);
  EXPECT_STREQ(speed->unit(), "rad/s");
  EXPECT_EQ(speed->name(), "wheel12_speed");
  const auto az = ChannelLayout::parse("az");
  ASSERT_TRUE(az);
  EXPECT_EQ(az->quantity, Quantity::kLinearAcceleration);
  EXPECT_EQ(az->index, 2);
  EXPECT_STREQ(az->unit(), "m/s^2");
  for (const char* bad : {"velL", "wheel_speed", "wheel-1_speed", "wheel01_speed", "wheel1_torque",
                          "wheel999_speed", "wheel1", ""}) {
    EXPECT_FALSE(ChannelLayout::parse(bad)) << bad;
  }
}

TEST(ChannelLayout, ProvidingIsTheSmallestLayoutForAModelsInputs) {
  auto l = ChannelLayout::providing({"wheel3_effort", "wz"});
  ASSERT_TRUE(l.ok());
  EXPECT_TRUE(l->hasImu());
  EXPECT_EQ(l->wheels(), 4);
  const auto rows = l->rowsOf({"wheel3_effort", "wz"});
  ASSERT_TRUE(rows.ok());
  EXPECT_EQ(*rows, (std::vector<int>{6 + 3 * 3 + 2, 2}));

  l = ChannelLayout::providing({"wheel0_speed"});
  ASSERT_TRUE(l.ok());
  EXPECT_FALSE(l->hasImu());
  EXPECT_EQ(l->wheels(), 1);

  const auto bad = ChannelLayout::providing({"wx", "curL"});
  EXPECT_EQ(bad.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_NE(bad.status().message().find("'curL'"), std::string::npos);
  EXPECT_EQ(ChannelLayout(false, 1).rowsOf({"wx"}).status().code(),
            absl::StatusCode::kInvalidArgument);
}

}  // namespace
}  // namespace regolith::telemetry
