#include "regolith/clients/ServerProcess.h"

#include <fcntl.h>
#include <signal.h>
#include <sys/wait.h>
#include <unistd.h>

#include <chrono>
#include <cstdlib>
#include <filesystem>
#include <fstream>
#include <thread>

#include "absl/strings/str_cat.h"

namespace regolith::clients {
namespace fs = std::filesystem;

std::string findServerBinary() {
  // $REGOLITH_SERVER is an address (as for every client command); the binary has its own name.
  if (const char* env = std::getenv("REGOLITH_SERVER_BINARY"); env && *env) return env;
  std::error_code ec;
  const fs::path self = fs::read_symlink("/proc/self/exe", ec);
  for (const fs::path& candidate :
       {self.parent_path() / "regolith-server",
        self.parent_path().parent_path() / "server" / "regolith-server"}) {
    if (fs::is_regular_file(candidate, ec)) return candidate.string();
  }
  return "regolith-server";  // rely on PATH
}

absl::StatusOr<std::unique_ptr<ServerProcess>> ServerProcess::start(
    const std::string& server_binary, const std::vector<std::string>& args,
    const std::string& work_dir, double timeout_s) {
  fs::create_directories(work_dir);
  const std::string port_file = (fs::path(work_dir) / "server.port").string();
  const std::string log_file = (fs::path(work_dir) / "server.log").string();
  fs::remove(port_file);
  std::vector<std::string> argv_s = {server_binary, "--address", "127.0.0.1:0", "--port-file",
                                     port_file};
  argv_s.insert(argv_s.end(), args.begin(), args.end());
  std::vector<char*> argv;
  for (auto& a : argv_s) argv.push_back(a.data());
  argv.push_back(nullptr);

  const pid_t pid = fork();
  if (pid < 0) return absl::InternalError("fork failed");
  if (pid == 0) {
    // The server handles its own signals: none stays blocked from a parent that waits for them.
    sigset_t none;
    sigemptyset(&none);
    sigprocmask(SIG_SETMASK, &none, nullptr);
    const int fd = ::open(log_file.c_str(), O_WRONLY | O_CREAT | O_TRUNC, 0644);
    if (fd >= 0) {
      dup2(fd, STDOUT_FILENO);
      dup2(fd, STDERR_FILENO);
    }
    execvp(argv[0], argv.data());
    _exit(127);
  }
  std::unique_ptr<ServerProcess> proc(new ServerProcess(pid, 0));
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(timeout_s);
  while (std::chrono::steady_clock::now() < deadline) {
    if (!proc->running()) {
      std::ifstream log(log_file);
      std::string text((std::istreambuf_iterator<char>(log)), {});
      return absl::UnavailableError(absl::StrCat("regolith-server exited during start-up: ", text));
    }
    std::ifstream in(port_file);
    int port = 0;
    if (in >> port && port > 0) {
      proc->port_ = port;
      return proc;
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(50));
  }
  return absl::UnavailableError(
      absl::StrCat("regolith-server did not listen within ", timeout_s, " s (see ", log_file, ")"));
}

bool ServerProcess::running() const {
  if (exited_) return false;
  int status = 0;
  if (waitpid(pid_, &status, WNOHANG) == pid_) exited_ = true;
  return !exited_;
}

absl::StatusOr<int> ServerProcess::stop(double grace_s) {
  if (exited_) return 0;
  kill(pid_, SIGTERM);
  const auto deadline = std::chrono::steady_clock::now() + std::chrono::duration<double>(grace_s);
  int status = 0;
  while (std::chrono::steady_clock::now() < deadline) {
    if (waitpid(pid_, &status, WNOHANG) == pid_) {
      exited_ = true;
      return WIFEXITED(status) ? WEXITSTATUS(status) : 128 + WTERMSIG(status);
    }
    std::this_thread::sleep_for(std::chrono::milliseconds(20));
  }
  kill(pid_, SIGKILL);
  waitpid(pid_, &status, 0);
  exited_ = true;
  return absl::DeadlineExceededError(
      absl::StrCat("regolith-server did not stop within ", grace_s, " s; killed"));
}

void ServerProcess::kill9() {
  if (exited_) return;
  kill(pid_, SIGKILL);
  int status = 0;
  waitpid(pid_, &status, 0);
  exited_ = true;
}

ServerProcess::~ServerProcess() {
  if (!exited_) (void)stop();
}

}  // namespace regolith::clients
