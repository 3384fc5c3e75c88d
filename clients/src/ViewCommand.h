#pragma once
// `regolith view`: serves the browser ground station (regolith/view/GroundStation.h) for a
// server until Ctrl-C; `regolith demo --view` serves it on the demo's map the same way.

#include <CLI/CLI.hpp>
#include <string>

#include "regolith/clients/RegolithClient.h"

namespace regolith::clients {

struct ViewFlags {
  std::string listen = "127.0.0.1:8080";  // HOST:PORT; port 0 picks a free one
  std::string web_dir;                    // empty: the build's page
  std::string tls_cert, tls_key;          // HTTPS for the page
  int interval_ms = 250;                  // map and fleet updates at most this often
};
void addViewFlags(CLI::App* command, ViewFlags& flags);

// Blocks SIGINT and SIGTERM in the calling thread and every thread it starts later, so that
// serveGroundStation's sigwait takes them; call it before threads start (`demo --view`).
void blockStopSignals();
// Serves until SIGINT or SIGTERM; the exit code (2 for bad flags, 1 when it cannot start).
int serveGroundStation(const std::string& server, const ConnectionOptions& connection,
                       const ViewFlags& flags);

class ViewCommand {
 public:
  ViewCommand(CLI::App& app, std::string& server, const ConnectionOptions& connection);
  CLI::App* command() const { return view_; }
  // The exit code, or -1 when `view` did not run.
  int run();

 private:
  std::string& server_;
  const ConnectionOptions& connection_;
  CLI::App* view_ = nullptr;
  ViewFlags flags_;
};

}  // namespace regolith::clients
