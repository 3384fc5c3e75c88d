#pragma once
// A small simulated site for tests that train (two short traverses of a 50-m site): its
// labelled logs and dataset.yaml in <dir>/data/logs, returned.

#include <filesystem>
#include <sstream>
#include <string>

#include "absl/status/statusor.h"
#include "regolith/clients/OfflineTools.h"

namespace regolith::testing {

inline absl::StatusOr<std::string> simulateSmallSite(const std::filesystem::path& dir) {
  clients::SimulateOptions sim;
  sim.out_dir = (dir / "data").string();
  sim.traverses = 2;
  sim.waypoints_per_traverse = 3;
  sim.site.width_m = sim.site.height_m = 50;
  std::ostringstream quiet;
  if (auto r = clients::simulate(sim, quiet); !r.ok()) return r.status();
  return (dir / "data" / "logs").string();
}

}  // namespace regolith::testing
