#include <gtest/gtest.h>

#include <sstream>

#include "regolith/server/EventLog.h"

namespace regolith::server {
namespace {

TEST(EventLog, ClientStringsCannotForgeLinesOrFieldsInTextLogs) {
  std::ostringstream out;
  EventLog log(out, /*json=*/false);
  log.info("stream_closed", {{"rover", "r1\n2026-01-01T00:00:00Z INFO forged"},
                             {"peer", "ipv4:127.0.0.1:5000"},
                             {"message", "a b=c"},
                             {"escape", "\x1b[2J"},
                             {"windows", 3}});
  const std::string text = out.str();
  ASSERT_FALSE(text.empty());
  EXPECT_EQ(text.find('\n'), text.size() - 1) << "one event, one line: " << text;
  EXPECT_EQ(text.find('\x1b'), std::string::npos);
  EXPECT_NE(text.find("rover=\"r1\\n2026"), std::string::npos) << text;
  EXPECT_NE(text.find("peer=ipv4:127.0.0.1:5000"), std::string::npos) << text;  // plain: as is
  EXPECT_NE(text.find("message=\"a b=c\""), std::string::npos) << text;
  EXPECT_NE(text.find("windows=3"), std::string::npos) << text;
}

TEST(EventLog, JsonLinesEscapeThemToo) {
  std::ostringstream out;
  EventLog log(out, /*json=*/true);
  log.info("e", {{"rover", "a\nb"}});
  const std::string text = out.str();
  EXPECT_EQ(text.find('\n'), text.size() - 1);
  EXPECT_EQ(nlohmann::json::parse(text)["rover"], "a\nb");
}

}  // namespace
}  // namespace regolith::server
