#include "regolith/clients/Predictions.h"

#include <csv.h>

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

}  // namespace

absl::Status writePredictions(const std::string& path, const classifier::EvalResult& result) {
  const auto cannot = [&] {
    return absl::PermissionDeniedError(absl::StrCat(path, ": cannot write"));
  };
  std::unique_ptr<std::FILE, FileCloser> file(std::fopen(path.c_str(), "w"));
  if (!file) return cannot();
  std::FILE* f = file.get();
  const auto& p = result.all;
  const auto& names = result.class_names;
  const bool csv = absl::EndsWithIgnoreCase(path, ".csv");
  std::vector<std::string> header = {"recording", "start_ns", "end_ns", "label", "predicted"};
  for (const auto& c : names) header.push_back("p_" + c);
  for (const char* h :
       {"predictive_entropy_nats", "expected_entropy_nats", "mutual_information_nats"})
    header.emplace_back(h);
  // Only bundles with a novelty model score windows.
  const bool scored = p.novelty_score.size() > 0;
  const bool density = p.terrain_density_nll.size() > 0;
  if (scored) {
    header.emplace_back("novelty_score");
    header.emplace_back("novel");
  }
  if (density) header.emplace_back("terrain_density_nll");
  const bool features = p.feature_density_nll.size() > 0;
  if (features) header.emplace_back("feature_density_nll");
  // With --prediction-vectors: the network's features, then the named signature values.
  const bool vectors = result.features.rows() == p.windows();
  const std::size_t vector_start = header.size();
  for (Eigen::Index k = 0; vectors && k < result.features.cols(); ++k)
    header.push_back(absl::StrCat("feature_", k));
  for (std::size_t k = 0; vectors && k < result.signature_names.size(); ++k)
    header.push_back("signature_" + result.signature_names[k]);
  const std::size_t vector_columns = header.size() - vector_start;
  const auto novel = [&](int i) { return classifier::isNovel(p.novelty_score(i)); };
  if (csv && !writeCsvRow(f, header)) return cannot();
  const auto className = [&](int k) {
    return k >= 0 && k < static_cast<int>(names.size()) ? names[static_cast<std::size_t>(k)]
                                                        : std::string();
  };
  for (int i = 0; i < p.windows(); ++i) {
    const auto& origin = result.origins[static_cast<std::size_t>(i)];
    if (csv) {
      std::vector<std::string> row = {
          origin.recording, absl::StrCat(origin.start_ns), absl::StrCat(origin.end_ns),
          result.labels[static_cast<std::size_t>(i)], className(p.predictedClass(i))};
      for (Eigen::Index k = 0; k < p.mean_probabilities.cols(); ++k)
        row.push_back(absl::StrCat(p.mean_probabilities(i, k)));
      row.push_back(absl::StrCat(p.predictive_entropy(i)));
      row.push_back(absl::StrCat(p.expected_entropy(i)));
      row.push_back(absl::StrCat(p.mutual_information(i)));
      if (scored) {
        row.push_back(absl::StrCat(p.novelty_score(i)));
        row.push_back(novel(i) ? "true" : "false");
      }
      if (density) row.push_back(absl::StrCat(p.terrain_density_nll(i)));
      if (features) row.push_back(absl::StrCat(p.feature_density_nll(i)));
      for (Eigen::Index k = 0; vectors && k < result.features.cols(); ++k)
        row.push_back(absl::StrCat(result.features(i, k)));
      for (Eigen::Index k = 0; vectors && k < result.signatures.cols(); ++k)
        row.push_back(absl::StrCat(result.signatures(i, k)));
      if (!writeCsvRow(f, row)) return cannot();
    } else {
      nlohmann::ordered_json j = {{"recording", origin.recording},
                                  {"start_ns", origin.start_ns},
                                  {"end_ns", origin.end_ns},
                                  {"label", result.labels[static_cast<std::size_t>(i)]},
                                  {"predicted", className(p.predictedClass(i))}};
      for (Eigen::Index k = 0; k < p.mean_probabilities.cols(); ++k)
        j["p_" + names[static_cast<std::size_t>(k)]] = p.mean_probabilities(i, k);
      j["predictive_entropy_nats"] = p.predictive_entropy(i);
      j["expected_entropy_nats"] = p.expected_entropy(i);
      j["mutual_information_nats"] = p.mutual_information(i);
      if (scored) {
        j["novelty_score"] = p.novelty_score(i);
        j["novel"] = novel(i);
      }
      if (density) j["terrain_density_nll"] = p.terrain_density_nll(i);
      if (features) j["feature_density_nll"] = p.feature_density_nll(i);
      for (std::size_t k = 0; k < vector_columns; ++k) {
        const auto f = static_cast<Eigen::Index>(k);
        const auto nf = result.features.cols();
        j[header[vector_start + k]] = f < nf ? result.features(i, f) : result.signatures(i, f - nf);
      }
      const std::string line =
          j.dump(-1, ' ', false, nlohmann::json::error_handler_t::replace) + "\n";
      if (std::fwrite(line.data(), 1, line.size(), f) != line.size()) return cannot();
    }
  }
  if (std::fclose(file.release()) != 0) return cannot();
  return absl::OkStatus();
}

}  // namespace regolith::clients
