#include "regolith/classifier/LabelledCsv.h"

#include <algorithm>
#include <charconv>
#include <cmath>
#include <filesystem>
#include <fstream>
#include <sstream>

#include "absl/strings/str_cat.h"
#include "absl/strings/str_split.h"
#include "absl/strings/string_view.h"

namespace regolith::classifier {
namespace {

absl::string_view trim(absl::string_view s) {
  while (!s.empty() && (s.front() == ' ' || s.front() == '\t')) s.remove_prefix(1);
  while (!s.empty() && (s.back() == ' ' || s.back() == '\t' || s.back() == '\r'))
    s.remove_suffix(1);
  return s;
}

absl::Status fieldError(const std::string& path, std::size_t line, const std::string& column,
                        absl::string_view what) {
  return absl::InvalidArgumentError(
      absl::StrCat(path, ":", line, ": column '", column, "': ", what));
}

}  // namespace

absl::StatusOr<Recording> readLabelledCsv(const std::string& path,
                                          const std::vector<std::string>& class_names) {
  std::ifstream in(path, std::ios::binary);
  if (!in) return absl::NotFoundError(absl::StrCat(path, ": cannot open"));
  std::stringstream buffer;
  buffer << in.rdbuf();
  const std::string text = buffer.str();

  std::vector<absl::string_view> lines = absl::StrSplit(text, '\n');
  while (!lines.empty() && trim(lines.back()).empty()) lines.pop_back();
  if (lines.empty()) return absl::InvalidArgumentError(absl::StrCat(path, ": empty file"));

  std::vector<std::string> header;
  for (auto h : absl::StrSplit(lines[0], ',')) header.emplace_back(trim(h));
  int time_col = -1, label_col = -1;
  std::vector<int> value_cols;
  Recording rec;
  rec.name = path;
  for (int c = 0; c < static_cast<int>(header.size()); ++c) {
    if (header[c] == kTimeColumn) {
      time_col = c;
    } else if (header[c] == kLabelColumn) {
      label_col = c;
    } else {
      value_cols.push_back(c);
      rec.columns.push_back(header[c]);
    }
  }
  if (time_col < 0) {
    return absl::InvalidArgumentError(absl::StrCat(path, ":1: missing column '", kTimeColumn, "'"));
  }

  const std::size_t rows = lines.size() - 1;
  rec.time_ns.reserve(rows);
  rec.values.resize(static_cast<Eigen::Index>(value_cols.size()), static_cast<Eigen::Index>(rows));
  if (label_col >= 0) rec.labels.reserve(rows);

  std::vector<absl::string_view> fields;
  fields.reserve(header.size());
  for (std::size_t r = 0; r < rows; ++r) {
    const std::size_t line_no = r + 2;
    fields.clear();
    for (auto f : absl::StrSplit(lines[r + 1], ',')) fields.push_back(trim(f));
    if (fields.size() != header.size()) {
      return absl::InvalidArgumentError(absl::StrCat(
          path, ":", line_no, ": expected ", header.size(), " fields, got ", fields.size()));
    }
    std::int64_t t = 0;
    const auto tf = fields[time_col];
    if (auto [p, ec] = std::from_chars(tf.data(), tf.data() + tf.size(), t);
        ec != std::errc() || p != tf.data() + tf.size()) {
      return fieldError(path, line_no, kTimeColumn, absl::StrCat("not an integer: '", tf, "'"));
    }
    if (!rec.time_ns.empty() && t <= rec.time_ns.back()) {
      return fieldError(
          path, line_no, kTimeColumn,
          absl::StrCat("time ", t, " does not increase (previous ", rec.time_ns.back(), ")"));
    }
    rec.time_ns.push_back(t);
    for (std::size_t v = 0; v < value_cols.size(); ++v) {
      const auto f = fields[value_cols[v]];
      float x = 0;
      auto [p, ec] = std::from_chars(f.data(), f.data() + f.size(), x);
      if (ec != std::errc() || p != f.data() + f.size() || !std::isfinite(x)) {
        return fieldError(path, line_no, rec.columns[v],
                          absl::StrCat("not a finite number: '", f, "'"));
      }
      rec.values(static_cast<Eigen::Index>(v), static_cast<Eigen::Index>(r)) = x;
    }
    if (label_col >= 0) {
      const auto name = fields[label_col];
      const auto it = std::find(class_names.begin(), class_names.end(), name);
      if (it == class_names.end()) {
        return fieldError(path, line_no, kLabelColumn, absl::StrCat("unknown class '", name, "'"));
      }
      rec.labels.push_back(static_cast<std::int32_t>(it - class_names.begin()));
    }
  }
  return rec;
}

absl::Status writeLabelledCsv(const std::string& path, const Recording& recording,
                              const std::vector<std::string>& class_names) {
  std::ofstream out(path);
  if (!out) return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write"));
  out << kTimeColumn;
  for (const auto& c : recording.columns) out << ',' << c;
  const bool labelled = !recording.labels.empty();
  if (labelled) out << ',' << kLabelColumn;
  out << '\n';
  char buf[32];
  for (Eigen::Index i = 0; i < recording.sampleCount(); ++i) {
    out << recording.time_ns[i];
    for (Eigen::Index c = 0; c < recording.values.rows(); ++c) {
      auto [p, ec] = std::to_chars(buf, buf + sizeof buf, recording.values(c, i));
      out << ',' << absl::string_view(buf, static_cast<std::size_t>(p - buf));
    }
    if (labelled) {
      const auto label = recording.labels[i];
      if (label < 0 || label >= static_cast<std::int32_t>(class_names.size())) {
        return absl::InvalidArgumentError(
            absl::StrCat(path, ": sample ", i, " has label ", label, " outside the class list"));
      }
      out << ',' << class_names[label];
    }
    out << '\n';
  }
  if (!out) return absl::DataLossError(absl::StrCat(path, ": write failed"));
  return absl::OkStatus();
}

absl::StatusOr<std::vector<std::string>> listCsvFiles(const std::string& directory) {
  std::error_code ec;
  if (!std::filesystem::is_directory(directory, ec)) {
    return absl::NotFoundError(absl::StrCat(directory, ": not a directory"));
  }
  std::vector<std::string> files;
  for (const auto& entry : std::filesystem::directory_iterator(directory)) {
    if (entry.is_regular_file() && entry.path().extension() == ".csv") {
      files.push_back(entry.path().string());
    }
  }
  std::sort(files.begin(), files.end());
  return files;
}

}  // namespace regolith::classifier
