#pragma once
// Starts a real `regolith-server` child process on a free loopback port and stops it again
// (SIGTERM, then SIGKILL after a grace period). Used by `regolith demo` and the e2e tests.

#include <sys/types.h>

#include <memory>
#include <string>
#include <vector>

#include "absl/status/statusor.h"

namespace regolith::clients {

class ServerProcess {
 public:
  // `args` are extra server flags (e.g. --model DIR); the address and port file are added.
  // The server's output goes to `log_path`. Unavailable when it does not come up in time.
  static absl::StatusOr<std::unique_ptr<ServerProcess>> start(const std::string& server_binary,
                                                              const std::vector<std::string>& args,
                                                              const std::string& work_dir,
                                                              double timeout_s = 60);
  ~ServerProcess();

  std::string address() const { return "127.0.0.1:" + std::to_string(port_); }
  int port() const { return port_; }
  pid_t pid() const { return pid_; }
  bool running() const;
  // Graceful stop; returns the exit status (0 for a clean shutdown).
  absl::StatusOr<int> stop(double grace_s = 10);
  // SIGKILL, as a crash would: no shutdown code runs.
  void kill9();

 private:
  ServerProcess(pid_t pid, int port) : pid_(pid), port_(port) {}
  pid_t pid_;
  int port_;
  mutable bool exited_ = false;
};

// The regolith-server binary: $REGOLITH_SERVER, next to this executable, or in the build tree.
std::string findServerBinary();

}  // namespace regolith::clients
