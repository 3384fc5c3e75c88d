#pragma once
// One server per data folder: an exclusive flock(2) on DIR/server.lock, which holds the owner's
// pid. The kernel drops the lock with the process (SIGKILL included), so a crash never leaves a
// stale lock behind; the pid in the file is only there to name the holder.

#include <memory>
#include <string>

#include "absl/status/statusor.h"

namespace regolith::server {

class DataDirLock {
 public:
  // FailedPrecondition naming the holder's pid when another process holds the folder;
  // PermissionDenied / NotFound naming the file when it cannot be opened.
  static absl::StatusOr<std::unique_ptr<DataDirLock>> acquire(const std::string& dir);
  ~DataDirLock();
  DataDirLock(const DataDirLock&) = delete;
  DataDirLock& operator=(const DataDirLock&) = delete;

  const std::string& path() const { return path_; }

 private:
  DataDirLock(int fd, std::string path) : fd_(fd), path_(std::move(path)) {}
  int fd_;
  std::string path_;
};

}  // namespace regolith::server
