#include "ViewCommand.h"

#include <csignal>
#include <iostream>

#include "absl/strings/numbers.h"
#include "absl/strings/str_cat.h"
#include "regolith/view/GroundStation.h"

namespace regolith::clients {

void addViewFlags(CLI::App* command, ViewFlags& flags) {
  command->add_option("--listen", flags.listen, "HOST:PORT the page is served on (port 0: any)")
      ->capture_default_str();
  command->add_option("--web-dir", flags.web_dir, "the built page (default: the build's web/)");
  command->add_option("--http-tls-cert", flags.tls_cert,
                      "PEM certificate: serve the page over HTTPS");
  command->add_option("--http-tls-key", flags.tls_key, "its private key (PEM)");
  command
      ->add_option("--interval-ms", flags.interval_ms, "map and rover updates at most this often")
      ->check(CLI::Range(50, 10000))
      ->capture_default_str();
}

namespace {
sigset_t stopSignals() {
  sigset_t set;
  sigemptyset(&set);
  sigaddset(&set, SIGINT);
  sigaddset(&set, SIGTERM);
  return set;
}
}  // namespace

void blockStopSignals() {
  const sigset_t set = stopSignals();
  pthread_sigmask(SIG_BLOCK, &set, nullptr);
}

int serveGroundStation(const std::string& server, const ConnectionOptions& connection,
                       const ViewFlags& flags) {
  view::GroundStationOptions options;
  options.server = server;
  options.connection = connection;
  const auto colon = flags.listen.rfind(':');
  if (colon == std::string::npos || colon == 0 ||
      !absl::SimpleAtoi(flags.listen.substr(colon + 1), &options.listen_port) ||
      options.listen_port < 0 || options.listen_port > 65535) {
    std::cerr << "regolith view: --listen: '" << flags.listen << "' is not HOST:PORT\n";
    return 2;
  }
  options.listen_host = flags.listen.substr(0, colon);
  options.web_dir = flags.web_dir;
  options.tls_cert_file = flags.tls_cert;
  options.tls_key_file = flags.tls_key;
  options.watch_interval_ms = flags.interval_ms;

  // Signals are taken by sigwait below, not by a handler: block them before any thread starts.
  blockStopSignals();
  const sigset_t stop_signals = stopSignals();
  auto station = view::GroundStation::start(options);
  if (!station.ok()) {
    std::cerr << "regolith view: " << station.status().message() << "\n";
    return station.status().code() == absl::StatusCode::kInvalidArgument ? 2 : 1;
  }
  std::cout << "ground station on " << (*station)->url() << " for " << server << " (Ctrl-C to stop)"
            << std::endl;
  int signal = 0;
  sigwait(&stop_signals, &signal);
  std::cout << "stopping the ground station" << std::endl;
  (*station)->stop();
  return 0;
}

ViewCommand::ViewCommand(CLI::App& app, std::string& server, const ConnectionOptions& connection)
    : server_(server), connection_(connection) {
  view_ = app.add_subcommand(
      "view", "serve the browser ground station for a server (live map, rovers, routes)");
  addViewFlags(view_, flags_);
}

int ViewCommand::run() {
  if (!*view_) return -1;
  return serveGroundStation(server_, connection_, flags_);
}

}  // namespace regolith::clients
