#include "regolith/clients/Predictions.h"

#include <csv.h>

#include <algorithm>
#include <cstdio>
#include <memory>
#include <nlohmann/json.hpp>

#include "absl/strings/match.h"
#include "absl/strings/str_cat.h"
#include "regolith/classifier/ModelBundle.h"

namespace regolith::clients {
namespace {

struct FileCloser {
  void operator()(std::FILE* f) const { std::fclose(f); }
};

// One CSV record: every field quoted by libcsv, comma-separated.
bool writeCsvRow(std::FILE* f, const std::vector<std::string>& fields) {
  for (std::size_t i = 0; i < fields.size(); ++i) {
    if (i > 0 && std::fputc(',', f) == EOF) return false;
    if (csv_fwrite(f, fields[i].data(), fields[i].size()) != 0) return false;
  }
  return std::fputc('\n', f) != EOF;
}

// One window's columns, in the file's order (Predictions.h); `fold` first when >= 0.
nlohmann::ordered_json rowOf(const classifier::EvalResult& result, int i, int fold) {
  const auto& p = result.all;
  const auto& names = result.class_names;
  const int k = p.predictedClass(i);
  const auto& origin = result.origins[static_cast<std::size_t>(i)];
  nlohmann::ordered_json j = nlohmann::ordered_json::object();
  if (fold >= 0) j["fold"] = fold;
  j["recording"] = origin.recording;
  j["start_ns"] = origin.start_ns;
  j["end_ns"] = origin.end_ns;
  j["label"] = result.labels[static_cast<std::size_t>(i)];
  j["predicted"] = k >= 0 && k < static_cast<int>(names.size()) ? names[static_cast<std::size_t>(k)]
                                                                : std::string();
  for (Eigen::Index c = 0; c < p.mean_probabilities.cols(); ++c)
    j["p_" + names[static_cast<std::size_t>(c)]] = p.mean_probabilities(i, c);
  j["predictive_entropy_nats"] = p.predictive_entropy(i);
  j["expected_entropy_nats"] = p.expected_entropy(i);
  j["mutual_information_nats"] = p.mutual_information(i);
  // Only bundles with a novelty model score windows.
  if (p.novelty_score.size() > 0) {
    j["novelty_score"] = p.novelty_score(i);
    j["novel"] = classifier::isNovel(p.novelty_score(i));
  }
  if (p.terrain_density_nll.size() > 0) j["terrain_density_nll"] = p.terrain_density_nll(i);
  if (p.feature_density_nll.size() > 0) j["feature_density_nll"] = p.feature_density_nll(i);
  if (p.waveform_residual.size() > 0) j["waveform_residual"] = p.waveform_residual(i);
  // With --prediction-vectors: the network's features, then the named signature values.
  if (result.features.rows() == p.windows()) {
    for (Eigen::Index f = 0; f < result.features.cols(); ++f)
      j[absl::StrCat("feature_", f)] = result.features(i, f);
    for (std::size_t s = 0; s < result.signature_names.size(); ++s)
      j["signature_" + result.signature_names[s]] =
          result.signatures(i, static_cast<Eigen::Index>(s));
  }
  return j;
}

// A JSON value as CSV text: numbers as absl prints them (floats with 6 significant digits).
std::string csvField(const nlohmann::ordered_json& v) {
  if (v.is_string()) return v.get<std::string>();
  if (v.is_boolean()) return v.get<bool>() ? "true" : "false";
  if (v.is_number_integer()) return absl::StrCat(v.get<std::int64_t>());
  return absl::StrCat(v.get<float>());
}

// Every row's keys once, each new key placed after the key before it in its own row (so a fold's
// extra p_<class> lands among the other probabilities).
std::vector<std::string> mergedHeader(const std::vector<nlohmann::ordered_json>& rows) {
  std::vector<std::string> header;
  for (const auto& row : rows) {
    auto at = header.begin();
    for (const auto& item : row.items()) {
      auto found = std::find(header.begin(), header.end(), item.key());
      at = found != header.end() ? found + 1 : header.insert(at, item.key()) + 1;
    }
  }
  return header;
}

// Streams the rows (one result's rows share their keys, so each result's first row gives the
// CSV header its columns). fold_column: results[k] is fold k's.
absl::Status writeRows(const std::string& path,
                       const std::vector<const classifier::EvalResult*>& results,
                       bool fold_column) {
  const auto cannot = [&] {
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write"));
  };
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "w"));
  if (!file) return cannot();
  std::FILE* f = file.get();
  const bool csv = absl::EndsWithIgnoreCase(path, ".csv");
  std::vector<std::string> header;
  if (csv) {
    std::vector<nlohmann::ordered_json> firsts;
    for (std::size_t k = 0; k < results.size(); ++k) {
      if (results[k]->all.windows() > 0)
        firsts.push_back(rowOf(*results[k], 0, fold_column ? static_cast<int>(k) : -1));
    }
    header = mergedHeader(firsts);
    if (!firsts.empty() && !writeCsvRow(f, header)) return cannot();
  }
  for (std::size_t k = 0; k < results.size(); ++k) {
    for (int i = 0; i < results[k]->all.windows(); ++i) {
      const auto row = rowOf(*results[k], i, fold_column ? static_cast<int>(k) : -1);
      if (csv) {
        std::vector<std::string> fields;
        for (const auto& key : header)
          fields.push_back(row.contains(key) ? csvField(row[key]) : std::string());
        if (!writeCsvRow(f, fields)) return cannot();
      } else {
        const std::string line =
            row.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
        if (std::fwrite(line.data(), 1, line.size(), f) != line.size()) return cannot();
      }
    }
  }
  if (std::fclose(file.release()) != 0) return cannot();
  return absl::OkStatus();
}

}  // namespace

absl::Status writePredictions(const std::string& path, const classifier::EvalResult& result) {
  return writeRows(path, {&result}, false);
}

absl::Status writeFoldPredictions(const std::string& path,
                                  const std::vector<const classifier::EvalResult*>& results) {
  return writeRows(path, results, true);
}

}  // namespace regolith::clients
