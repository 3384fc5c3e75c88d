#include "regolith/classifier/DatasetLoader.h"

#include <algorithm>
#include <cmath>
#include <filesystem>
#include <map>
#include <set>

#include "absl/strings/str_cat.h"
#include "regolith/telemetry/CsvTable.h"
#include "regolith/telemetry/Windowing.h"

namespace regolith::classifier {
namespace fs = std::filesystem;
namespace {

double medianRateHz(const std::vector<telemetry::Timestamp>& t) {
  if (t.size() < 2) return 0;
  std::vector<telemetry::Timestamp> dt(t.size() - 1);
  for (std::size_t i = 1; i < t.size(); ++i) dt[i - 1] = t[i] - t[i - 1];
  std::nth_element(dt.begin(), dt.begin() + dt.size() / 2, dt.end());
  return 1e9 / static_cast<double>(dt[dt.size() / 2]);
}

struct RawStream {
  const StreamSpec* spec;
  telemetry::CsvTable table;
};

// Aligns the streams of one log onto the common clock over their overlap.
absl::StatusOr<telemetry::Recording> align(const std::string& name, std::vector<RawStream>& streams,
                                double rate_hz, RecordingFinding& finding) {
  telemetry::Timestamp t0 = INT64_MIN, t1 = INT64_MAX;
  for (const auto& s : streams) {
    t0 = std::max(t0, s.table.time_ns.front());
    t1 = std::min(t1, s.table.time_ns.back());
    finding.streams.push_back(
        {s.spec->name, medianRateHz(s.table.time_ns), s.table.time_ns.size()});
  }
  if (t1 <= t0)
    return absl::FailedPreconditionError(
        absl::StrCat(name, ": the streams do not overlap in time"));
  telemetry::Recording rec;
  rec.name = rec.source = name;
  std::vector<telemetry::ChannelMatrix> parts;
  Eigen::Index rows = 0;
  for (const auto& s : streams) {
    parts.push_back(resample(s.table.time_ns, s.table.values, t0, t1, rate_hz, s.spec->resample,
                             parts.empty() ? &rec.time_ns : nullptr));
    rows += parts.back().rows();
    rec.columns.insert(rec.columns.end(), s.table.columns.begin(), s.table.columns.end());
  }
  rec.values.resize(rows, parts.front().cols());
  Eigen::Index r = 0;
  for (const auto& p : parts) {
    rec.values.middleRows(r, p.rows()) = p;
    r += p.rows();
  }
  finding.duration_s = static_cast<double>(rec.sampleCount()) / rate_hz;
  return rec;
}

// Cuts stretches of at least `min_seconds` where the mean |speed| stays under the threshold;
// returns the moving segments (each a Recording sharing the log's `source`).
std::vector<telemetry::Recording> trimIdle(telemetry::Recording rec, const IdleTrimming& idle, double rate_hz,
                                double& trimmed_s) {
  trimmed_s = 0;
  if (idle.speed_channels.empty()) return {std::move(rec)};
  const auto rows = *rec.columnIndices(idle.speed_channels);  // validated by the spec
  // The same standstill test the server's windower applies (telemetry::IdleRule).
  telemetry::IdleRule rule;
  rule.speed_rows.assign(rows.begin(), rows.end());
  rule.threshold = idle.threshold;
  const Eigen::Index n = rec.sampleCount();
  std::vector<bool> idle_sample(static_cast<std::size_t>(n));
  for (Eigen::Index i = 0; i < n; ++i)
    idle_sample[i] = rule.standstill([&](int r) { return rec.values(r, i); });
  const auto min_run = telemetry::IdleRule::framesFor(idle.min_seconds, rate_hz);
  std::vector<std::pair<Eigen::Index, Eigen::Index>> keep;  // [begin, end)
  Eigen::Index begin = 0;
  for (Eigen::Index i = 0; i < n;) {
    if (!idle_sample[i]) {
      ++i;
      continue;
    }
    Eigen::Index j = i;
    while (j < n && idle_sample[j]) ++j;
    if (j - i >= min_run) {
      if (i > begin) keep.emplace_back(begin, i);
      trimmed_s += static_cast<double>(j - i) / rate_hz;
      begin = j;
    }
    i = j;
  }
  if (begin < n) keep.emplace_back(begin, n);
  if (keep.size() == 1 && keep[0].first == 0 && keep[0].second == n) return {std::move(rec)};
  std::vector<telemetry::Recording> out;
  for (std::size_t k = 0; k < keep.size(); ++k) {
    const auto [b, e] = keep[k];
    telemetry::Recording seg;
    seg.name = absl::StrCat(rec.name, "#", k);
    seg.source = rec.source;
    seg.columns = rec.columns;
    seg.time_ns.assign(rec.time_ns.begin() + b, rec.time_ns.begin() + e);
    seg.values = rec.values.middleCols(b, e - b);
    if (!rec.labels.empty()) seg.labels.assign(rec.labels.begin() + b, rec.labels.begin() + e);
    out.push_back(std::move(seg));
  }
  return out;
}

absl::Status loadClassFolders(const DatasetSpec& spec, LoadedDataset& out,
                              std::vector<std::pair<telemetry::Recording, RecordingFinding>>& logs) {
  std::error_code ec;
  if (!fs::is_directory(spec.root, ec))
    return absl::NotFoundError(absl::StrCat(spec.root, ": dataset root is not a directory"));
  out.class_names = spec.classes;
  if (out.class_names.empty()) {
    for (const auto& e : fs::directory_iterator(spec.root)) {
      if (e.is_directory()) out.class_names.push_back(e.path().filename().string());
    }
    std::sort(out.class_names.begin(), out.class_names.end());
  }
  if (out.class_names.empty())
    return absl::NotFoundError(absl::StrCat(spec.root, ": no class folders"));
  for (std::size_t k = 0; k < out.class_names.size(); ++k) {
    const fs::path dir = fs::path(spec.root) / out.class_names[k];
    if (!fs::is_directory(dir, ec))
      return absl::NotFoundError(absl::StrCat(dir.string(), ": class folder not found"));
    // id -> file per stream
    std::map<std::string, std::map<std::string, fs::path>> by_id;
    for (const auto& e : fs::directory_iterator(dir)) {
      const std::string file = e.path().filename().string();
      if (e.path().extension() != ".csv") continue;
      for (const auto& s : spec.streams) {
        const std::string head = s.prefix + "_";
        if (file.rfind(head, 0) == 0)
          by_id[file.substr(head.size(), file.size() - head.size() - 4)][s.name] = e.path();
      }
    }
    for (const auto& [id, files] : by_id) {
      const std::string name = absl::StrCat(out.class_names[k], "/", id);
      std::vector<RawStream> streams;
      std::string missing;
      for (const auto& s : spec.streams) {
        const auto it = files.find(s.name);
        if (it == files.end()) {
          missing = absl::StrCat("no ", s.prefix, "_", id, ".csv (stream ", s.name, ")");
          break;
        }
        auto table =
            telemetry::readCsvTable(it->second.string(), {s.time_column, s.time_unit, s.channels, ""});
        if (!table.ok()) return table.status();
        streams.push_back({&s, std::move(*table)});
      }
      if (!missing.empty()) {
        out.report.skipped.push_back(absl::StrCat(name, ": ", missing));
        continue;
      }
      RecordingFinding finding;
      finding.name = name;
      finding.label = out.class_names[k];
      auto rec = align(name, streams, spec.rate_hz, finding);
      if (!rec.ok()) {
        out.report.skipped.push_back(absl::StrCat(name, ": ", rec.status().message()));
        continue;
      }
      rec->labels.assign(static_cast<std::size_t>(rec->sampleCount()),
                         static_cast<std::int32_t>(k));
      logs.emplace_back(std::move(*rec), std::move(finding));
    }
  }
  return absl::OkStatus();
}

absl::Status loadLabelledCsv(const DatasetSpec& spec, LoadedDataset& out,
                             std::vector<std::pair<telemetry::Recording, RecordingFinding>>& logs) {
  std::error_code ec;
  if (!fs::is_directory(spec.root, ec))
    return absl::NotFoundError(absl::StrCat(spec.root, ": dataset root is not a directory"));
  std::vector<fs::path> files;
  const std::string& prefix = spec.streams.front().prefix;
  for (const auto& e : fs::directory_iterator(spec.root)) {
    const auto name = e.path().filename().string();
    if (e.is_regular_file() && e.path().extension() == ".csv" && name.rfind(prefix, 0) == 0)
      files.push_back(e.path());
  }
  std::sort(files.begin(), files.end());
  if (files.empty())
    return absl::NotFoundError(absl::StrCat(spec.root, ": no ", prefix, "*.csv recordings"));
  std::set<std::string> seen_labels;
  std::vector<std::pair<telemetry::Recording, std::vector<std::string>>> raw;
  for (const auto& f : files) {
    // One file holds every stream; read each stream's columns (they share the file's rows).
    std::vector<RawStream> streams;
    std::vector<std::string> labels;
    for (const auto& s : spec.streams) {
      auto table =
          telemetry::readCsvTable(f.string(), {s.time_column, s.time_unit, s.channels, spec.label_column});
      if (!table.ok()) return table.status();
      if (labels.empty()) labels = table->labels;
      streams.push_back({&s, std::move(*table)});
    }
    RecordingFinding finding;
    finding.name = f.filename().string();
    finding.label = "(per row)";
    auto rec = align(f.string(), streams, spec.rate_hz, finding);
    if (!rec.ok()) return rec.status();
    // Labels follow the first stream's rows, held onto the clock.
    const auto& t = streams.front().table.time_ns;
    std::vector<std::string> held;
    std::size_t j = 0;
    for (const auto tk : rec->time_ns) {
      while (j + 1 < t.size() && t[j + 1] <= tk) ++j;
      held.push_back(labels[j]);
    }
    for (const auto& l : held) seen_labels.insert(l);
    raw.emplace_back(std::move(*rec), std::move(held));
    logs.emplace_back(telemetry::Recording{}, std::move(finding));
  }
  out.class_names = spec.classes.empty()
                        ? std::vector<std::string>(seen_labels.begin(), seen_labels.end())
                        : spec.classes;
  for (std::size_t i = 0; i < raw.size(); ++i) {
    auto& [rec, labels] = raw[i];
    rec.labels.reserve(labels.size());
    for (std::size_t r = 0; r < labels.size(); ++r) {
      const auto it = std::find(out.class_names.begin(), out.class_names.end(), labels[r]);
      // Rows of a class outside the chosen subset stay unlabelled and never form a window.
      rec.labels.push_back(it == out.class_names.end()
                               ? telemetry::kUnlabelled
                               : static_cast<std::int32_t>(it - out.class_names.begin()));
    }
    logs[i].first = std::move(rec);
  }
  return absl::OkStatus();
}

}  // namespace

telemetry::ChannelMatrix resample(const std::vector<telemetry::Timestamp>& time_ns, const telemetry::ChannelMatrix& values,
                       telemetry::Timestamp t0, telemetry::Timestamp t1, double rate_hz, ResampleMode mode,
                       std::vector<telemetry::Timestamp>* grid_ns) {
  const double period = 1e9 / rate_hz;
  const auto count =
      static_cast<Eigen::Index>(std::floor(static_cast<double>(t1 - t0) / period)) + 1;
  const Eigen::Index channels = values.rows();
  telemetry::ChannelMatrix out(channels, count);
  if (grid_ns) grid_ns->resize(static_cast<std::size_t>(count));
  const std::size_t n = time_ns.size();
  std::size_t j = 0;
  for (Eigen::Index k = 0; k < count; ++k) {
    const telemetry::Timestamp t = t0 + static_cast<telemetry::Timestamp>(std::llround(static_cast<double>(k) * period));
    if (grid_ns) (*grid_ns)[static_cast<std::size_t>(k)] = t;
    while (j + 1 < n && time_ns[j + 1] <= t) ++j;
    const auto jj = static_cast<Eigen::Index>(j);
    if (mode == ResampleMode::kHold || j + 1 >= n || time_ns[j] >= t) {
      for (Eigen::Index c = 0; c < channels; ++c) out(c, k) = values(c, jj);
    } else {
      const float u = static_cast<float>(static_cast<double>(t - time_ns[j]) /
                                         static_cast<double>(time_ns[j + 1] - time_ns[j]));
      for (Eigen::Index c = 0; c < channels; ++c)
        out(c, k) = values(c, jj) + u * (values(c, jj + 1) - values(c, jj));
    }
  }
  return out;
}

absl::StatusOr<LoadedDataset> loadDataset(const DatasetSpec& spec) {
  if (auto s = spec.validate(); !s.ok()) return s;
  LoadedDataset out;
  std::vector<std::pair<telemetry::Recording, RecordingFinding>> logs;
  const auto status = spec.layout == Layout::kClassFolders ? loadClassFolders(spec, out, logs)
                                                           : loadLabelledCsv(spec, out, logs);
  if (!status.ok()) return status;
  if (logs.empty()) return absl::NotFoundError(absl::StrCat(spec.root, ": no complete recordings"));
  out.report.class_seconds.assign(out.class_names.size(), 0.0);
  for (auto& [rec, finding] : logs) {
    for (auto& seg : trimIdle(std::move(rec), spec.idle, spec.rate_hz, finding.idle_trimmed_s)) {
      for (auto l : seg.labels) {
        if (l >= 0) out.report.class_seconds[l] += 1.0 / spec.rate_hz;
      }
      out.recordings.push_back(std::move(seg));
    }
    out.report.idle_trimmed_s += finding.idle_trimmed_s;
    out.report.recordings.push_back(std::move(finding));
  }
  return out;
}

}  // namespace regolith::classifier
