#pragma once
// What every end-to-end suite needs: simulated training logs on a 60 m site, a small CNN + MC
// dropout bundle trained on them, and a mission traverse across the same site.

#include <gtest/gtest.h>

#include <filesystem>
#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"
#include "regolith/clients/ServerProcess.h"
#include "regolith/telemetry/Recording.h"

namespace regolith::e2e {

// A fresh working folder under the temp directory, named after the suite and this process.
std::filesystem::path freshDir(const std::string& suite);

// Simulates `traverses` logs into <dir>/train and trains a bundle into `bundle_dir`
// (filters 8/8, kernels 8/5, pool 4, fused inputs, window 400, step 100, 10-s split blocks).
absl::Status trainSmallModel(const std::filesystem::path& dir, const std::string& bundle_dir,
                             int traverses = 2, int epochs = 1);

// The mission: (-20, -20) -> (20, -15) -> (15, 20) on the same simulated site.
telemetry::Recording missionLog();

// One real server per suite, shared by its tests: the suite's SetUpTestSuite fills dir_ (and
// mission_ if it wants one) and calls startServer; TearDownTestSuite stops the server within
// Suite::kStopSeconds, expects a clean exit and removes the folder. CRTP gives every suite its
// own statics.
template <typename Suite>
class ServerSuite : public ::testing::Test {
 protected:
  static constexpr double kStopSeconds = 10;

  static void startServer(const std::vector<std::string>& args) {
    auto server =
        clients::ServerProcess::start(REGOLITH_SERVER_BINARY, args, (*dir_ / "server").string());
    ASSERT_TRUE(server.ok()) << server.status();
    server_ = server->release();
  }

  static void TearDownTestSuite() {
    if (server_) {
      auto code = server_->stop(Suite::kStopSeconds);
      EXPECT_TRUE(code.ok() && *code == 0) << "server did not shut down cleanly";
      delete server_;
      server_ = nullptr;
    }
    delete mission_;
    mission_ = nullptr;
    if (dir_) std::filesystem::remove_all(*dir_);
    delete dir_;
    dir_ = nullptr;
  }

  static inline std::filesystem::path* dir_ = nullptr;
  static inline telemetry::Recording* mission_ = nullptr;
  static inline clients::ServerProcess* server_ = nullptr;
};

}  // namespace regolith::e2e
