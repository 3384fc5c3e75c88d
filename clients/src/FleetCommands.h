#pragma once
// The ground-station commands for running a fleet: models list|load, metrics, map watch|reset,
// stream (a simulated rover) and loadtest. Registered on the CLI app before parsing.

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "regolith/clients/LoadTest.h"
#include "regolith/clients/RegolithClient.h"

namespace regolith::clients {

// Connection defaults, from the client config file (--config FILE on the command line, or
// $REGOLITH_CONFIG; keys server, token, tls_ca, tls_cert, tls_key, tls_server_name), then the
// environment ($REGOLITH_SERVER, $REGOLITH_TOKEN); flags override both. Address default:
// 127.0.0.1:50051. A config file that is missing or unreadable (NotFound), not YAML, or has a
// key not listed here (InvalidArgument) is an error naming the file and the key, never ignored.
// `server_given` (optional) says whether the address came from the config or environment.
absl::Status connectionDefaults(int argc, char** argv, std::string& server,
                                ConnectionOptions& options, bool* server_given = nullptr);
// --server, --token and the TLS flags on a client command.
void addConnectionFlags(CLI::App* command, std::string& server, ConnectionOptions& options);

class FleetCommands {
 public:
  // `server` and `json_path` are shared with the other commands' flags.
  FleetCommands(CLI::App& app, std::string& server, const ConnectionOptions& connection,
                std::string& json_path);
  // Subcommands whose `--server` the caller adds with the others'.
  std::vector<CLI::App*> clientCommands() const;
  // The exit code of the command that ran, or -1 when none of these did.
  int run();
  // Whether the address came from the config or $REGOLITH_SERVER (not only the default): the
  // load test then uses it rather than starting a server of its own.
  void setServerGiven(bool given) { server_given_ = given; }

 private:
  int runModels();
  int runMetrics();
  int runWatch();
  int runReset();
  int runStream();

  std::string& server_;
  const ConnectionOptions& connection_;
  std::string& json_path_;
  CLI::App *models_ = nullptr, *models_list_ = nullptr, *models_load_ = nullptr;
  CLI::App *metrics_ = nullptr, *watch_ = nullptr, *reset_ = nullptr, *stream_ = nullptr;
  CLI::App* loadtest_ = nullptr;
  std::string model_name_;
  double load_false_alarm_ = 0;  // models load --novelty-false-alarm; 0: the server's
  // map watch
  double watch_seconds_ = 0;
  int watch_interval_ms_ = 1000, watch_tile_cells_ = 64;
  // map reset
  bool confirm_ = false;
  // stream
  std::string rover_id_ = "sim-rover";
  double stream_seconds_ = 60, stream_speed_ = 1;
  std::vector<double> stream_from_, stream_to_;
  std::uint64_t stream_seed_ = 11;
  LoadTestOptions load_;
  std::string rovers_text_ = "10";
  bool server_given_ = false;
};

}  // namespace regolith::clients
