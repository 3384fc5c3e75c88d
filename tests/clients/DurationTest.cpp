#include "regolith/clients/Duration.h"

#include <gtest/gtest.h>

namespace regolith::clients {
namespace {

TEST(Duration, BudgetsReadAsDurations) {
  EXPECT_DOUBLE_EQ(*parseDuration("20m"), 1200);
  EXPECT_DOUBLE_EQ(*parseDuration("90s"), 90);
  EXPECT_DOUBLE_EQ(*parseDuration("1.5h"), 5400);
  EXPECT_DOUBLE_EQ(*parseDuration("1h30m"), 5400);
  EXPECT_DOUBLE_EQ(*parseDuration("600"), 600);
  for (const char* bad : {"", "m", "20x", "-5m", "0", "1h-2m", "..5m", "5m3"}) {
    const auto s = parseDuration(bad).status();
    EXPECT_EQ(s.code(), absl::StatusCode::kInvalidArgument) << bad;
    EXPECT_NE(s.message().find("--budget"), std::string::npos) << s;
  }
}

}  // namespace
}  // namespace regolith::clients
