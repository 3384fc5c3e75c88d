#pragma once
// The ground-station commands that ask a server about its map: info, replay, map get | export |
// save | snapshots, and plan (also offline, on a GeoTIFF export with --map). Registered on the
// CLI app before parsing; run() runs the one that was given.

#include <CLI/CLI.hpp>
#include <string>
#include <vector>

#include "regolith/clients/RegolithClient.h"

namespace regolith::clients {

class MapCommands {
 public:
  // `server`, `connection` and `json_path` are shared with the other commands' flags.
  MapCommands(CLI::App& app, std::string& server, const ConnectionOptions& connection,
              std::string& json_path);
  // Subcommands whose `--server` the caller adds with the others'.
  std::vector<CLI::App*> clientCommands() const;
  // The exit code of the command that ran, or -1 when none of these did.
  int run();

 private:
  void addReplay(CLI::App& app);
  void addMap(CLI::App& app);
  void addPlan(CLI::App& app);
  void addInfo(CLI::App& app);
  // --region and --layers into a GetMap / ExportMap request.
  template <typename Request>
  absl::Status select(Request& req) const;
  int runInfo(RegolithClient& client);
  int runReplay(RegolithClient& client);
  int runSnapshots(RegolithClient& client);  // map save, map snapshots
  int runMapGet(RegolithClient& client);
  int runMapExport(RegolithClient& client);
  int runPlan(RegolithClient& client);

  std::string& server_;
  const ConnectionOptions& connection_;
  std::string& json_path_;
  // Flag targets and subcommands, named after their flags.
  std::string log_path_;
  std::string rover_id_ = "rover-1";
  double speed_ = 0;
  int chunk_samples_ = 50;
  CLI::App* replay_ = nullptr;
  CLI::App* map_ = nullptr;
  CLI::App* map_get_ = nullptr;
  CLI::App* map_export_ = nullptr;
  std::string format_ = "geotiff";
  std::string out_path_;
  std::string compression_ = "deflate";
  unsigned compression_level_ = 0;
  std::vector<double> region_values_;
  std::vector<std::string> layer_names_;
  std::string snapshot_name_;
  bool overwrite_ = false;
  CLI::App* map_save_ = nullptr;
  CLI::App* map_snapshots_ = nullptr;
  std::vector<double> from_;
  std::vector<double> to_;
  double risk_ = 0;
  double seconds_ = 1;
  std::string planner_name_ = "informed-rrt*";
  CLI::App* plan_ = nullptr;
  bool geographic_ = false;
  std::string map_file_;
  std::string geojson_path_;
  std::string gpkg_path_;
  std::string unknown_policy_ = "prior";
  double cvar_alpha_ = 0;
  std::vector<double> risk_sweep_;
  std::string novel_policy_ = "unknown";
  bool route_cost_ = false;
  CLI::App* info_ = nullptr;
};

}  // namespace regolith::clients
