#include "regolith/server/DataDirLock.h"

#include <fcntl.h>
#include <sys/file.h>
#include <unistd.h>

#include <cerrno>
#include <cstring>
#include <filesystem>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "absl/strings/strip.h"

namespace regolith::server {

absl::StatusOr<std::unique_ptr<DataDirLock>> DataDirLock::acquire(const std::string& dir) {
  const std::string path = (std::filesystem::path(dir) / "server.lock").string();
  const int fd = ::open(path.c_str(), O_RDWR | O_CREAT | O_CLOEXEC, 0644);
  if (fd < 0) {
    const int e = errno;
    const std::string why =
        absl::StrCat(path, ": cannot open the data folder's lock: ", std::strerror(e));
    return e == ENOENT ? absl::NotFoundError(why) : absl::PermissionDeniedError(why);
  }
  if (::flock(fd, LOCK_EX | LOCK_NB) != 0) {
    char text[32] = {};
    const ssize_t n = ::pread(fd, text, sizeof(text) - 1, 0);
    ::close(fd);
    long long pid = 0;
    const bool named = n > 0 && absl::SimpleAtoi(absl::StripAsciiWhitespace(text), &pid);
    return absl::FailedPreconditionError(
        absl::StrCat(dir, " is in use by another regolith-server",
                     named ? absl::StrCat(" (pid ", pid, ")") : std::string(), "; ", path,
                     " is locked. One server per --data-dir"));
  }
  const std::string pid = absl::StrCat(::getpid(), "\n");
  if (::ftruncate(fd, 0) != 0 ||
      ::pwrite(fd, pid.data(), pid.size(), 0) != static_cast<ssize_t>(pid.size())) {
    const int e = errno;
    ::close(fd);
    return absl::PermissionDeniedError(
        absl::StrCat(path, ": cannot write the pid: ", std::strerror(e)));
  }
  return std::unique_ptr<DataDirLock>(new DataDirLock(fd, path));
}

DataDirLock::~DataDirLock() {
  // Emptied first, so a reader never names a pid that no longer holds it.
  [[maybe_unused]] const int emptied = ::ftruncate(fd_, 0);
  ::close(fd_);
}

}  // namespace regolith::server
