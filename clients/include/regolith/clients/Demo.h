#pragma once
// `regolith demo`: the whole mission path locally on simulated data — simulate a site and
// logs, train a small model (unless one is given), start the real server on loopback, stream
// a mission log, fetch and export the map, plan routes — then a summary (and summary.json).

#include <cstdint>
#include <string>

namespace regolith::clients {

struct DemoOptions {
  std::string out_dir = "demo-out";
  std::string model_dir;  // empty: train one into <out>/model
  std::uint64_t seed = 7;
  int training_traverses = 6;
  int epochs = 10;
  double plan_seconds = 2.0;
};

// Returns the process exit code (0 on success).
int runDemo(const DemoOptions& options);

}  // namespace regolith::clients
