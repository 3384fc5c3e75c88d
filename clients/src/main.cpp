// regolith: the ground-station and research CLI. Each command group registers its subcommands
// and flags (ResearchCommands, MapCommands, FleetCommands); main() parses and runs the one given.
#include <CLI/CLI.hpp>
#include <functional>
#include <iostream>
#include <memory>

#include "CliOutput.h"
#include "Completion.h"
#include "FleetCommands.h"
#include "MapCommands.h"
#include "ResearchCommands.h"
#include "ViewCommand.h"
#include "regolith/Version.h"
#include "regolith/cluster/MpiJob.h"

int main(int argc, char** argv) {
  // Under mpirun / srun every rank runs this same command line (ClusterStudies.h).
  std::unique_ptr<regolith::cluster::MpiJob> mpi;
  if (regolith::cluster::launchedUnderMpi()) {
    auto job = regolith::cluster::MpiJob::join(&argc, &argv);
    if (!job.ok()) {
      std::cerr << "regolith: " << job.status().message() << "\n";
      return 1;
    }
    mpi = std::move(*job);
  }
  CLI::App app{"Regolith: uncertainty-aware terrain advisory for planetary rovers"};
  app.require_subcommand(1);
  app.fallthrough();  // `regolith info --config FILE`: the app's flags after a command too
  std::string server, json_path;
  regolith::clients::ConnectionOptions connection;
  bool server_given = false;
  if (auto s = regolith::clients::connectionDefaults(argc, argv, server, connection, &server_given);
      !s.ok()) {
    std::cerr << "regolith: " << s.message() << "\n";
    return 2;
  }
  app.set_version_flag("--version", std::string("regolith ") + REGOLITH_VERSION);
  std::string client_config;
  app.add_option("--config", client_config,
                 "client YAML config (server, token, tls_ca, tls_cert, tls_key); also "
                 "$REGOLITH_CONFIG");

  // The command groups, in the order `regolith --help` lists them.
  regolith::clients::ResearchCommands research(app, json_path);
  research.setMpiJob(mpi.get());
  regolith::clients::MapCommands map(app, server, connection, json_path);
  regolith::clients::FleetCommands fleet(app, server, connection, json_path);
  regolith::clients::ViewCommand view(app, server, connection);
  std::vector<CLI::App*> client_commands = map.clientCommands();
  for (auto* sub : fleet.clientCommands()) client_commands.push_back(sub);
  client_commands.push_back(view.command());
  for (auto* sub : client_commands) regolith::clients::addConnectionFlags(sub, server, connection);
  auto* completion = app.add_subcommand("completion", "print a shell completion script");
  std::string completion_shell = "bash";
  completion->add_option("shell", completion_shell, "bash")
      ->check(CLI::IsMember({"bash"}))
      ->capture_default_str();
  fleet.setServerGiven(server_given);
  try {
    app.parse(argc, argv);
  } catch (const CLI::ParseError& e) {
    // Help and --version exit 0; every usage error exits 2 (see CliOutput.h).
    const int code = app.exit(e);
    return code == 0 ? 0 : 2;
  }
  if (*completion) {
    std::cout << regolith::clients::bashCompletion(app, "regolith");
    return 0;
  }
  regolith::clients::routeHumanOutput(json_path);
  for (const auto& run : {std::function<int()>([&] { return research.run(); }),
                          std::function<int()>([&] { return map.run(); }),
                          std::function<int()>([&] { return fleet.run(); }),
                          std::function<int()>([&] { return view.run(); })}) {
    if (const int rc = run(); rc >= 0) {
      if (mpi) mpi->end(rc);  // a job that lost workers ends by MPI_Abort(rc)
      return rc;
    }
  }
  return 1;
}
