#include <gtest/gtest.h>
#include <unistd.h>

#include <filesystem>
#include <fstream>

#include "regolith/server/DataDirLock.h"

namespace regolith::server {
namespace {
namespace fs = std::filesystem;

fs::path freshDir(const std::string& name) {
  const auto dir = fs::temp_directory_path() / (name + "_" + std::to_string(::getpid()));
  fs::remove_all(dir);
  fs::create_directories(dir);
  return dir;
}

TEST(DataDirLock, ASecondHolderIsRefusedNamingTheFirstsPid) {
  const auto dir = freshDir("regolith_lock");
  auto first = DataDirLock::acquire(dir.string());
  ASSERT_TRUE(first.ok()) << first.status();
  // flock(2) locks belong to an open file, so a second open in this process conflicts too.
  auto second = DataDirLock::acquire(dir.string());
  ASSERT_FALSE(second.ok());
  EXPECT_EQ(second.status().code(), absl::StatusCode::kFailedPrecondition);
  EXPECT_NE(second.status().message().find("pid " + std::to_string(::getpid())), std::string::npos)
      << second.status();
  EXPECT_NE(second.status().message().find(dir.string()), std::string::npos);
  first->reset();  // released: the folder can be taken again
  auto third = DataDirLock::acquire(dir.string());
  EXPECT_TRUE(third.ok()) << third.status();
  fs::remove_all(dir);
}

TEST(DataDirLock, AFolderThatCannotHoldTheLockIsNamed) {
  auto missing = DataDirLock::acquire("/nonexistent/regolith/data");
  ASSERT_FALSE(missing.ok());
  EXPECT_EQ(missing.status().code(), absl::StatusCode::kNotFound);
  EXPECT_NE(missing.status().message().find("/nonexistent/regolith/data/server.lock"),
            std::string::npos);
}

}  // namespace
}  // namespace regolith::server
