#include <gmock/gmock.h>
#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "regolith/classifier/Novelty.h"
#include "regolith/server/ServerConfig.h"

namespace regolith::server {
namespace {
namespace fs = std::filesystem;
using ::testing::HasSubstr;

absl::StatusOr<ServerConfig> parse(std::vector<std::string> flags) {
  flags.insert(flags.begin(), "regolith-server");
  return parseServerConfig(flags);
}

fs::path writeYaml(const std::string& name, const std::string& text) {
  const auto path = fs::temp_directory_path() / (name + std::to_string(::getpid()) + ".yaml");
  std::ofstream(path) << text;
  return path;
}

TEST(ServerConfig, FlagsFillTheTypedFields) {
  auto c = parse({"--model", "m", "--map-size", "200,100", "--resolution", "2", "--map-origin",
                  "-100,-50", "--max-streams", "7", "--inference-threads", "3", "--tls-cert",
                  "c.pem", "--tls-key", "k.pem", "--data-dir", "/tmp/d"});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->models.model, "m");
  const auto g = c->map.geometry();
  EXPECT_EQ(g.columns, 100);
  EXPECT_EQ(g.rows, 50);
  EXPECT_DOUBLE_EQ(g.origin_m.x(), -100);
  EXPECT_EQ(c->service.max_streams, 7);
  EXPECT_EQ(c->service.batcher.threads, 3);
  EXPECT_EQ(c->listen.tls.cert, "c.pem");
  EXPECT_EQ(c->map.data_dir, "/tmp/d");
  EXPECT_EQ(c->listen.address, "127.0.0.1:50051");  // the default
  EXPECT_EQ(c->models.inference_precision, "bundle");
  EXPECT_EQ(c->models.novelty_false_alarm, 0);  // each bundle's own
  EXPECT_TRUE(c->loopbackOnly());
}

TEST(ServerConfig, TheNoveltyShareIsZeroOrOneLoadModelTakes) {
  for (const double share : {0.0, classifier::NoveltyModel::kLowestFalseAlarmSetting, 0.02,
                             classifier::NoveltyModel::kHighestFalseAlarmSetting}) {
    auto c = parse({"--model", "m", "--novelty-false-alarm", absl::StrCat(share)});
    ASSERT_TRUE(c.ok()) << share << ": " << c.status();
    EXPECT_DOUBLE_EQ(c->models.novelty_false_alarm, share);
  }
}

TEST(ServerConfig, TheFileGivesTheSameKeysAndFlagsWin) {
  const auto file = writeYaml("regolith_config_",
                              "model: from-file\nresolution: 0.25\nmap-size: [40, 20]\n"
                              "address: 0.0.0.0:6000\nmax-plan-seconds: 9\n");
  auto c = parse({"--config", file.string(), "--resolution", "1"});
  ASSERT_TRUE(c.ok()) << c.status();
  EXPECT_EQ(c->models.model, "from-file");
  EXPECT_DOUBLE_EQ(c->map.resolution_m, 1);  // the flag over the file
  EXPECT_EQ(c->map.geometry().columns, 40);
  EXPECT_DOUBLE_EQ(c->service.max_plan_seconds, 9);
  EXPECT_FALSE(c->loopbackOnly());
  fs::remove(file);
}

TEST(ServerConfig, AnUnknownKeyInTheFileIsNamed) {
  const auto file = writeYaml("regolith_config_typo_", "model: m\nresolutoin: 0.25\n");
  auto c = parse({"--config", file.string()});
  EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
  EXPECT_THAT(std::string(c.status().message()), HasSubstr("resolutoin"));
  fs::remove(file);
}

TEST(ServerConfig, RulesAcrossOptionsNameTheOption) {
  const auto message = [](std::vector<std::string> flags) {
    auto c = parse(std::move(flags));
    EXPECT_EQ(c.status().code(), absl::StatusCode::kInvalidArgument);
    return std::string(c.status().message());
  };
  EXPECT_THAT(message({}), HasSubstr("--model is required"));
  EXPECT_THAT(message({"--model", "m", "--resolution", "0"}), HasSubstr("--resolution"));
  EXPECT_THAT(message({"--model", "m", "--map-size", "1e9,1e9", "--resolution", "0.01"}),
              HasSubstr("2^31 cells"));
  EXPECT_THAT(message({"--model", "m", "--tls-cert", "c.pem"}), HasSubstr("--tls-key"));
  EXPECT_THAT(message({"--model", "m", "--tls-client-ca", "ca.pem"}), HasSubstr("--tls-cert"));
  EXPECT_THAT(message({"--model", "m", "--inference-threads", "0"}),
              HasSubstr("--inference-threads"));
  EXPECT_THAT(message({"--model", "m", "--inference-precision", "int8"}),
              HasSubstr("--inference-precision"));
  EXPECT_THAT(message({"--model", "m", "--novelty-false-alarm", "0.7"}),
              HasSubstr("--novelty-false-alarm"));
  // Below LoadModel's lowest share too (not 0, which means each bundle's own).
  EXPECT_THAT(message({"--model", "m", "--novelty-false-alarm", "0.0005"}),
              HasSubstr("--novelty-false-alarm"));
}

}  // namespace
}  // namespace regolith::server
