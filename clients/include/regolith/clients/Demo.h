#pragma once
// `regolith demo`: the whole mission path locally on simulated data — simulate a site and
// logs, train a small model (unless one is given), start the real server on loopback, stream
// a mission log, fetch and export the map, plan routes — then a summary (and summary.json).

#include <cstdint>
#include <functional>
#include <string>

#include "regolith/classifier/Training.h"

namespace regolith::clients {

struct DemoOptions {
  std::string out_dir = "demo-out";
  std::string model_dir;  // empty: train one into <out>/model
  std::uint64_t seed = 7;
  int training_traverses = 6;
  int epochs = 10;
  double plan_seconds = 2.0;
  // Set (`regolith demo --view`): once the summary is out, the demo's server stays up and this
  // runs with its address (the ground station, until Ctrl-C); its result is the exit code.
  std::function<int(const std::string& server_address)> view;
};

// The demo and load test's model: one small 1-D CNN with MC dropout on the fused inputs
// (IMU + 4 wheels), window 400, step 100, trained on `data` into `out_dir`.
classifier::TrainingJob defaultModelCommand(const std::string& data, const std::string& out_dir,
                                            int epochs, std::uint64_t seed);

// Returns the process exit code (0 on success).
int runDemo(const DemoOptions& options);

}  // namespace regolith::clients
