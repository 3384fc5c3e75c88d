#include "E2eSupport.h"

#include <unistd.h>

#include <sstream>

#include "regolith/classifier/Training.h"
#include "regolith/clients/OfflineTools.h"
#include "regolith/sim/Rover.h"
#include "regolith/sim/Site.h"

namespace regolith::e2e {
namespace {

clients::SimulateOptions siteOptions(const std::filesystem::path& dir, int traverses) {
  clients::SimulateOptions sim;
  sim.out_dir = (dir / "train").string();
  sim.traverses = traverses;
  sim.waypoints_per_traverse = 3;
  sim.site.width_m = sim.site.height_m = 60;
  return sim;
}

}  // namespace

std::filesystem::path freshDir(const std::string& suite) {
  const auto dir = std::filesystem::temp_directory_path() /
                   ("regolith_" + suite + "_" + std::to_string(::getpid()));
  std::filesystem::remove_all(dir);
  return dir;
}

absl::Status trainSmallModel(const std::filesystem::path& dir, const std::string& bundle_dir,
                             int traverses, int epochs) {
  std::ostringstream quiet;
  const auto sim = siteOptions(dir, traverses);
  if (auto data = clients::simulate(sim, quiet); !data.ok()) return data.status();
  classifier::TrainingJob train;
  train.data = (dir / "train" / "logs").string();
  train.out_dir = bundle_dir;
  train.model.filters = {8, 8};
  train.model.kernels = {8, 5};
  train.model.pool = 4;
  train.training.epochs = epochs;
  // 10-s blocks: with 20-s ones, a two-traverse site's few sand blocks can all fall outside the
  // training part, and a model cannot be trained on one class.
  train.split.block_seconds = 10;
  return classifier::trainBundle(train, quiet).status();
}

telemetry::Recording missionLog() {
  const auto site = sim::Site::generate(siteOptions({}, 1).site);
  return sim::simulateTraverse(*site, {{-20, -20}, {20, -15}, {15, 20}}, sim::RoverOptions{});
}

}  // namespace regolith::e2e
