#pragma once
// The novelty models' plain-text files (Densities.cpp, Waveforms.cpp): "<magic> 1", then
// whitespace-separated finite numbers.

#include <Eigen/Core>
#include <cmath>
#include <fstream>
#include <string>

#include "absl/status/status.h"
#include "absl/strings/str_cat.h"

namespace regolith::classifier {

// Reads one file of that grammar.
struct DensityReader {
  explicit DensityReader(std::string p) : path(std::move(p)), stream(path) {}
  // FailedPrecondition when unreadable, InvalidArgument for another magic or version.
  absl::Status open(const std::string& magic) {
    if (!stream) return absl::FailedPreconditionError(absl::StrCat(path, ": cannot read"));
    std::string word;
    int version = 0;
    if (!(stream >> word >> version) || word != magic || version != 1)
      return bad(absl::StrCat("not a version-1 ", magic, " file"));
    return absl::OkStatus();
  }
  absl::Status bad(const std::string& why) const {
    return absl::InvalidArgumentError(absl::StrCat(path, ": ", why));
  }
  bool value(double& v) { return static_cast<bool>(stream >> v) && std::isfinite(v); }
  bool vector(Eigen::VectorXd& v, long n) {
    v.resize(n);
    for (long i = 0; i < n; ++i)
      if (!value(v[i])) return false;
    return true;
  }
  // A lower-triangular factor, row by row, with a positive diagonal.
  bool factor(Eigen::MatrixXd& l, long n) {
    l = Eigen::MatrixXd::Zero(n, n);
    for (long r = 0; r < n; ++r)
      for (long c = 0; c <= r; ++c)
        if (!value(l(r, c))) return false;
    return (l.diagonal().array() > 0).all();
  }
  std::string path;
  std::ifstream stream;
};

// Writes the same grammar: rows of numbers, a lower-triangular factor row by row.
struct DensityWriter {
  DensityWriter(std::string p, const std::string& magic) : path(std::move(p)), stream(path) {
    stream.precision(9);
    stream << magic << " 1\n";
  }
  template <typename V>
  void row(const V& v) {
    for (Eigen::Index i = 0; i < v.size(); ++i) stream << (i ? " " : "") << v[i];
    stream << '\n';
  }
  void factor(const Eigen::MatrixXd& l) {
    for (Eigen::Index r = 0; r < l.rows(); ++r) row(l.row(r).head(r + 1));
  }
  absl::Status finish() {
    stream.flush();
    if (!stream) return absl::DataLossError(absl::StrCat(path, ": write failed"));
    return absl::OkStatus();
  }
  std::string path;
  std::ofstream stream;
};

}  // namespace regolith::classifier
