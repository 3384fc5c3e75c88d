#include "regolith/telemetry/CsvTable.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <cstring>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_join.h"

namespace regolith::telemetry {
namespace {

// Splits one line at commas into `fields` (views into `line`), trimming blanks and '\r'.
void splitFields(const char* begin, const char* end,
                 std::vector<std::pair<const char*, const char*>>& fields) {
  fields.clear();
  const char* start = begin;
  for (const char* p = begin;; ++p) {
    if (p == end || *p == ',') {
      const char* a = start;
      const char* b = p;
      while (a < b && (*a == ' ' || *a == '\t')) ++a;
      while (b > a && (b[-1] == ' ' || b[-1] == '\t' || b[-1] == '\r')) --b;
      fields.emplace_back(a, b);
      if (p == end) return;
      start = p + 1;
    }
  }
}

absl::Status fieldError(const std::string& path, std::size_t line, const std::string& column,
                        const std::string& what) {
  return absl::InvalidArgumentError(
      absl::StrCat(path, ":", line, ": column '", column, "': ", what));
}

// The header's columns the spec asks for: time, label (-1 when absent), and the channels in
// the table's order (every other column when the spec names none).
struct ColumnPlan {
  int time = -1, label = -1;
  std::vector<int> channels;
  std::vector<std::string> channel_names;
};

absl::StatusOr<ColumnPlan> planColumns(const std::vector<std::string>& header,
                                       const CsvColumns& spec, const std::string& path) {
  const auto find = [&](const std::string& name) -> int {
    const auto it = std::find(header.begin(), header.end(), name);
    return it == header.end() ? -1 : static_cast<int>(it - header.begin());
  };
  const auto missing = [&](const std::string& name) {
    return absl::InvalidArgumentError(absl::StrCat(
        path, ":1: missing column '", name, "' (header has: ", absl::StrJoin(header, ", "), ")"));
  };
  ColumnPlan plan;
  plan.time = find(spec.time_column);
  if (plan.time < 0) return missing(spec.time_column);
  if (!spec.label_column.empty()) {
    plan.label = find(spec.label_column);
    if (plan.label < 0 && spec.label_required) return missing(spec.label_column);
  }
  if (spec.channels.empty()) {
    for (int c = 0; c < static_cast<int>(header.size()); ++c) {
      if (c != plan.time && c != plan.label && header[c] != spec.label_column)
        plan.channels.push_back(c), plan.channel_names.push_back(header[c]);
    }
  } else {
    for (const auto& name : spec.channels) {
      const int c = find(name);
      if (c < 0) return missing(name);
      plan.channels.push_back(c);
      plan.channel_names.push_back(name);
    }
  }
  return plan;
}

// One row's time field in ns: an integer for "ns", else a finite number times `scale`.
absl::StatusOr<Timestamp> parseTime(const char* a, const char* b, bool integer_time, double scale,
                                    const std::string& path, std::size_t line,
                                    const std::string& column) {
  Timestamp t = 0;
  if (integer_time) {
    auto [q, ec] = std::from_chars(a, b, t);
    if (ec != std::errc() || q != b) {
      return fieldError(path, line, column,
                        absl::StrCat("not an integer: '", std::string(a, b), "'"));
    }
    return t;
  }
  double ts = 0;
  auto [q, ec] = std::from_chars(a, b, ts);
  if (ec != std::errc() || q != b || !std::isfinite(ts) || std::abs(ts * scale) > 9.2e18) {
    return fieldError(path, line, column,
                      absl::StrCat("not a valid time: '", std::string(a, b), "'"));
  }
  return static_cast<Timestamp>(std::llround(ts * scale));
}

}  // namespace

absl::StatusOr<double> timeUnitToNs(const std::string& unit) {
  if (unit == "s") return 1e9;
  if (unit == "ms") return 1e6;
  if (unit == "us") return 1e3;
  if (unit == "ns") return 1.0;
  return absl::InvalidArgumentError(
      absl::StrCat("time unit '", unit, "' is not one of s, ms, us, ns"));
}

absl::StatusOr<CsvTable> readCsvTable(const std::string& path, const CsvColumns& spec) {
  auto scale = timeUnitToNs(spec.time_unit);
  if (!scale.ok())
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", scale.status().message()));
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();

  const char* p = text.data();
  const char* const end = text.data() + text.size();
  const auto nextLine = [&](const char*& b, const char*& e) {
    if (p >= end) return false;
    b = p;
    e = static_cast<const char*>(std::memchr(p, '\n', static_cast<std::size_t>(end - p)));
    if (!e) e = end;
    p = e + 1;
    return true;
  };
  const char *lb = nullptr, *le = nullptr;
  if (!nextLine(lb, le) || le == lb)
    return absl::InvalidArgumentError(absl::StrCat(path, ": empty file"));
  std::vector<std::pair<const char*, const char*>> fields;
  splitFields(lb, le, fields);
  std::vector<std::string> header;
  for (const auto& [a, b] : fields) header.emplace_back(a, b);
  auto plan = planColumns(header, spec, path);
  if (!plan.ok()) return plan.status();
  CsvTable table;
  table.columns = plan->channel_names;

  // Parse rows into a row-major scratch buffer, then transpose once.
  std::vector<float> rows;
  const std::size_t width = plan->channels.size();
  rows.reserve(text.size() / 8);
  std::size_t line = 1;
  while (nextLine(lb, le)) {
    ++line;
    if (le == lb || (le - lb == 1 && *lb == '\r')) continue;  // blank line
    splitFields(lb, le, fields);
    if (fields.size() != header.size()) {
      return absl::InvalidArgumentError(absl::StrCat(path, ":", line, ": expected ", header.size(),
                                                     " fields, got ", fields.size()));
    }
    const auto [ta, tb] = fields[plan->time];
    auto t = parseTime(ta, tb, spec.time_unit == "ns", *scale, path, line, spec.time_column);
    if (!t.ok()) return t.status();
    if (!table.time_ns.empty() && *t <= table.time_ns.back()) {
      return fieldError(
          path, line, spec.time_column,
          absl::StrCat(*t == table.time_ns.back() ? "duplicated" : "decreasing", " time ", *t,
                       " ns (previous row ", table.time_ns.back(), " ns)"));
    }
    table.time_ns.push_back(*t);
    for (std::size_t v = 0; v < width; ++v) {
      const auto [a, b] = fields[plan->channels[v]];
      float x = 0;
      auto [q, ec] = std::from_chars(a, b, x);
      if (ec != std::errc() || q != b || !std::isfinite(x)) {
        return fieldError(path, line, table.columns[v],
                          absl::StrCat("not a finite number: '", std::string(a, b), "'"));
      }
      rows.push_back(x);
    }
    if (plan->label >= 0)
      table.labels.emplace_back(fields[plan->label].first, fields[plan->label].second);
  }
  if (table.time_ns.empty())
    return absl::InvalidArgumentError(absl::StrCat(path, ": no data rows"));
  const auto n = static_cast<Eigen::Index>(table.time_ns.size());
  table.values =
      Eigen::Map<const ChannelMatrix>(rows.data(), n, static_cast<Eigen::Index>(width)).transpose();
  return table;
}

}  // namespace regolith::telemetry
