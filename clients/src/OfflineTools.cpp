#include "regolith/clients/OfflineTools.h"

#include <filesystem>
#include <fstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_format.h"
#include "regolith/classifier/Training.h"
#include "regolith/clients/RouteReport.h"
#include "regolith/mapping/VectorExport.h"
#include "regolith/telemetry/LabelledCsv.h"

namespace regolith::clients {
namespace fs = std::filesystem;

absl::StatusOr<SimulateResult> simulate(const SimulateOptions& o, std::ostream& progress) {
  if (o.rover.wheel_rate_hz > o.rover.rate_hz) {
    return absl::InvalidArgumentError(absl::StrFormat(
        "--wheel-rate-hz %g exceeds --rate-hz %g: the wheel readings are written on the log clock",
        o.rover.wheel_rate_hz, o.rover.rate_hz));
  }
  auto site = sim::Site::generate(o.site);
  if (!site.ok()) return site.status();
  const fs::path out(o.out_dir);
  std::error_code ec;
  fs::create_directories(out / "logs", ec);
  if (ec) return absl::PermissionDeniedError(absl::StrCat(o.out_dir, ": ", ec.message()));
  SimulateResult result;
  result.class_names = site->classNames();
  result.ground_truth = (out / "site.tif").string();
  if (auto s = site->writeGroundTruth(result.ground_truth); !s.ok()) return s;
  nlohmann::json features = nlohmann::json::array();
  std::vector<mapping::GeoLine> tracks;
  for (int t = 0; t < o.traverses; ++t) {
    const auto waypoints = sim::randomWaypoints(*site, o.waypoints_per_traverse, 8.0,
                                                o.site.seed * 1000 + o.rover.seed * 100 + t);
    sim::RoverOptions rover = o.rover;
    rover.seed = o.rover.seed * 7919 + t;
    auto rec = sim::simulateTraverse(*site, waypoints, rover);
    const auto path = (out / "logs" / absl::StrFormat("%s_%02d.csv", o.prefix, t)).string();
    if (auto s = telemetry::writeLabelledCsv(path, rec, site->classNames()); !s.ok()) return s;
    result.samples += static_cast<std::size_t>(rec.sampleCount());
    // The driven track at 1 Hz, in the body's geographic coordinates (longitude, latitude).
    nlohmann::json line = nlohmann::json::array();
    mapping::GeoLine track;
    const auto xi = *rec.columnIndex("x_m"), yi = *rec.columnIndex("y_m");
    const auto every = static_cast<Eigen::Index>(rover.rate_hz);
    for (Eigen::Index i = 0; i < rec.sampleCount(); i += every) {
      if (auto g = site->frame().toGeographic({rec.values(xi, i), rec.values(yi, i)}); g.ok()) {
        line.push_back({g->longitude_deg, g->latitude_deg});
        track.points.push_back(*g);
      }
    }
    track.strings["log"] = fs::path(path).filename().string();
    track.numbers["seconds"] = static_cast<double>(rec.sampleCount()) / rover.rate_hz;
    if (track.points.size() >= 2) tracks.push_back(std::move(track));
    features.push_back({{"type", "Feature"},
                        {"geometry", {{"type", "LineString"}, {"coordinates", line}}},
                        {"properties",
                         {{"log", fs::path(path).filename().string()},
                          {"seconds", static_cast<double>(rec.sampleCount()) / rover.rate_hz}}}});
    result.logs.push_back(path);
    progress << absl::StrFormat("  simulate [%d/%d] %s: %.0f s\n", t + 1, o.traverses, path,
                                rec.sampleCount() / rover.rate_hz);
  }
  result.tracks = (out / "tracks.geojson").string();
  std::ofstream(result.tracks) << nlohmann::json{{"type", "FeatureCollection"},
                                                 {"name", "regolith simulated tracks"},
                                                 {"crs", geoJsonCrs(site->frame().geographicCrs())},
                                                 {"body_crs", o.site.body_crs},
                                                 {"features", features}}
                                      .dump()
                               << "\n";
  if (auto s = mapping::writeGeoPackageLines((out / "tracks.gpkg").string(), "tracks",
                                             site->frame().geographicCrs(), tracks);
      !s.ok())
    return s;
  // The spec beside the logs makes the folder a dataset: `--data <out>/logs` just works.
  const auto spec =
      classifier::simulatorSpec(".", site->classNames(), o.rover.wheels, o.rover.rate_hz);
  if (auto s = classifier::writeSpec(spec, (out / "logs" / "dataset.yaml").string(), "."); !s.ok())
    return s;
  return result;
}

namespace {

// One line per recording (label, seconds, idle trimmed, each stream's median rate); the same
// as JSON. `total` gets the seconds of all of them.
nlohmann::json recordingTable(const classifier::TrainingData& l, std::ostream& out, double& total) {
  const auto& report = l.dataset.report;
  out << absl::StrFormat("  %-24s %-12s %9s %9s", "recording", "label", "seconds", "idle s");
  for (const auto& s : l.spec.streams) out << absl::StrFormat(" %10s", s.name + " Hz");
  out << "\n";
  nlohmann::json recordings = nlohmann::json::array();
  for (const auto& r : report.recordings) {
    out << absl::StrFormat("  %-24s %-12s %9.1f %9.1f", r.name, r.label, r.duration_s,
                           r.idle_trimmed_s);
    nlohmann::json rates = nlohmann::json::object();
    for (const auto& s : r.streams) {
      out << absl::StrFormat(" %10.2f", s.median_rate_hz);
      rates[s.stream] = s.median_rate_hz;
    }
    out << "\n";
    total += r.duration_s;
    recordings.push_back({{"name", r.name},
                          {"label", r.label},
                          {"duration_s", r.duration_s},
                          {"idle_trimmed_s", r.idle_trimmed_s},
                          {"rates_hz", rates}});
  }
  return recordings;
}

}  // namespace

absl::StatusOr<nlohmann::json> summariseDataset(const std::string& data, const std::string& root,
                                                const telemetry::WindowSpec& windows,
                                                const classifier::SplitOptions& split,
                                                std::ostream& out) {
  auto loaded =
      classifier::loadTrainingData(data, root, "fused", nullptr, windows, split, std::nullopt);
  if (!loaded.ok()) return loaded.status();
  const auto& l = *loaded;
  const auto& report = l.dataset.report;
  const auto& classes = l.dataset.class_names;
  out << absl::StrFormat(
      "dataset %s (%s, %.0f Hz clock), root %s\n", l.spec.source,
      l.spec.layout == classifier::Layout::kClassFolders ? "class-folders" : "labelled-csv",
      l.spec.rate_hz, l.spec.root);
  double total = 0;
  const auto recordings = recordingTable(l, out, total);
  for (const auto& s : report.skipped) out << "  skipped " << s << "\n";
  // Policy: a recording (or trimmed segment) shorter than one window yields no window; it is
  // listed here rather than failing the dataset.
  std::vector<std::string> short_recordings;
  for (const auto& rec : l.dataset.recordings) {
    if (rec.sampleCount() < windows.span()) {
      short_recordings.push_back(rec.name);
      out << absl::StrFormat("  shorter than one window (%d samples): %s (%d samples)\n",
                             windows.span(), rec.name, rec.sampleCount());
    }
  }
  out << absl::StrFormat("  %d recordings, %.1f s in all, %.1f s idle trimmed\n",
                         report.recordings.size(), total, report.idle_trimmed_s);
  nlohmann::json balance = nlohmann::json::object();
  out << "  class balance:";
  for (std::size_t k = 0; k < classes.size(); ++k) {
    out << absl::StrFormat(" %s %.1f s", classes[k], report.class_seconds[k]);
    balance[classes[k]] = report.class_seconds[k];
  }
  out << "\n";
  nlohmann::json parts = nlohmann::json::object();
  out << absl::StrFormat(
      "  windows of %d samples, step %d, %.0f-s blocks (seed %d); %d mixed windows dropped\n",
      windows.window_samples, windows.step_samples, split.block_seconds, split.seed,
      l.parts.dropped_mixed);
  for (const auto& [name, batch] :
       {std::pair<const char*, const classifier::WindowBatch*>{"train", &l.parts.train},
        {"validation", &l.parts.validation},
        {"test", &l.parts.test}}) {
    const auto counts = classifier::classCounts(*batch, classes.size());
    out << absl::StrFormat("  %-10s %6d windows:", name, batch->count);
    nlohmann::json per_class = nlohmann::json::object();
    for (std::size_t k = 0; k < classes.size(); ++k) {
      out << absl::StrFormat(" %s %d", classes[k], counts[k]);
      per_class[classes[k]] = counts[k];
    }
    out << "\n";
    parts[name] = {{"windows", batch->count}, {"per_class", per_class}};
  }
  return nlohmann::json{
      {"spec", l.spec.source},     {"root", l.spec.root},
      {"rate_hz", l.spec.rate_hz}, {"recordings", recordings},
      {"skipped", report.skipped}, {"shorter_than_one_window", short_recordings},
      {"total_seconds", total},    {"idle_trimmed_s", report.idle_trimmed_s},
      {"class_seconds", balance},  {"mixed_windows_dropped", l.parts.dropped_mixed},
      {"windows", parts}};
}

}  // namespace regolith::clients
