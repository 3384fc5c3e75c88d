// The two densities behind novelty scores (Novelty.h): class Gaussians over window
// signatures (TerrainDensity) and over the network's features (FeatureDensity).
#include <Eigen/Cholesky>
#include <algorithm>
#include <cmath>
#include <complex>
#include <limits>
#include <unsupported/Eigen/FFT>

#include "DensityFiles.h"
#include "absl/strings/str_cat.h"
#include "regolith/classifier/Novelty.h"

namespace regolith::classifier {
namespace {

// Signatures are logs of spreads and energies; a floor keeps flat channels finite.
constexpr double kLogFloor = 1e-6;
// Standardisation never divides by less: a feature constant in training stays comparable.
constexpr double kMinFeatureScale = 1e-2;

Eigen::MatrixXd signatures(const float* windows, int count, int channels, int samples) {
  const int d = channels * kSignaturePerChannel;
  Eigen::MatrixXd out(d, count);  // one column per window
  for (int i = 0; i < count; ++i) {
    windowSignature(windows + static_cast<std::size_t>(i) * channels * samples, channels, samples,
                    out.col(i).data());
  }
  return out;
}

Eigen::MatrixXd whiteningOf(const Eigen::MatrixXd& cholesky) {
  return cholesky.triangularView<Eigen::Lower>().solve(
      Eigen::MatrixXd::Identity(cholesky.rows(), cholesky.cols()));
}

}  // namespace

void windowSignature(const float* window, int channels, int samples, double* out) {
  // Kept per thread: the plan (twiddles) for a window length is made once.
  thread_local Eigen::FFT<double> fft = [] {
    Eigen::FFT<double> f;
    f.SetFlag(Eigen::FFT<double>::HalfSpectrum);  // real input: bins 0..n/2 are all we read
    return f;
  }();
  std::vector<double> centred(static_cast<std::size_t>(samples));
  std::vector<std::complex<double>> spectrum;
  const int bins = samples / 2;  // FFT bins 1..bins above DC
  for (int c = 0; c < channels; ++c) {
    const float* x = window + static_cast<std::size_t>(c) * samples;
    double mean = 0;
    for (int t = 0; t < samples; ++t) mean += x[t];
    mean /= samples;
    double var = 0;
    for (int t = 0; t < samples; ++t) {
      centred[static_cast<std::size_t>(t)] = x[t] - mean;
      var += centred[static_cast<std::size_t>(t)] * centred[static_cast<std::size_t>(t)];
    }
    var /= samples;
    double* o = out + static_cast<std::ptrdiff_t>(c) * kSignaturePerChannel;
    o[0] = mean;
    o[1] = 0.5 * std::log(var + kLogFloor);
    fft.fwd(spectrum, centred);
    for (int b = 0; b < kSignatureBands; ++b) {
      // Bins [lo, hi) of band b; a short window repeats bins rather than leaving a band empty.
      const int lo = 1 + b * bins / kSignatureBands;
      const int hi = std::max(lo + 1, 1 + (b + 1) * bins / kSignatureBands);
      double energy = 0;
      int used = 0;
      for (int k = lo; k < hi && k < static_cast<int>(spectrum.size()); ++k, ++used)
        energy += std::norm(spectrum[static_cast<std::size_t>(k)]);
      o[2 + b] = std::log(energy / std::max(used, 1) / samples + kLogFloor);
    }
  }
}

std::vector<std::string> signatureNames(const std::vector<std::string>& channels) {
  std::vector<std::string> names;
  for (const auto& c : channels) {
    names.push_back(c + "_mean");
    names.push_back(c + "_log_spread");
    for (int b = 0; b < kSignatureBands; ++b) names.push_back(absl::StrCat(c, "_band_", b));
  }
  return names;
}

absl::StatusOr<TerrainDensity> TerrainDensity::fit(const WindowBatch& windows, int classes,
                                                   double shrinkage) {
  if (windows.count == 0 || windows.channels <= 0 || windows.window <= 1) {
    return absl::InvalidArgumentError("terrain density: no training windows");
  }
  TerrainDensity out;
  out.channels_ = windows.channels;
  out.samples_ = windows.window;
  const Eigen::MatrixXd x =
      signatures(windows.data.data(), windows.count, windows.channels, windows.window);
  const auto d = x.rows();
  out.feature_mean_ = x.rowwise().mean();
  const Eigen::MatrixXd centred = x.colwise() - out.feature_mean_;
  out.feature_scale_ = (centred.array().square().rowwise().sum() / static_cast<double>(x.cols()))
                           .sqrt()
                           .max(kMinFeatureScale);
  const Eigen::MatrixXd z = centred.array().colwise() / out.feature_scale_.array();
  for (int k = 0; k < classes; ++k) {
    std::vector<Eigen::Index> members;
    for (int i = 0; i < windows.count; ++i)
      if (windows.labels[static_cast<std::size_t>(i)] == k) members.push_back(i);
    if (members.size() < 2) continue;
    Eigen::MatrixXd zk(d, static_cast<Eigen::Index>(members.size()));
    for (std::size_t m = 0; m < members.size(); ++m)
      zk.col(static_cast<Eigen::Index>(m)) = z.col(members[m]);
    ClassGaussian g;
    g.mean = zk.rowwise().mean();
    const Eigen::MatrixXd r = zk.colwise() - g.mean;
    Eigen::MatrixXd cov = r * r.transpose() / static_cast<double>(members.size());
    const double mean_variance = cov.trace() / static_cast<double>(d);
    cov *= (1.0 - shrinkage);
    cov.diagonal().array() += shrinkage * mean_variance + 1e-9;
    Eigen::LLT<Eigen::MatrixXd> llt(cov);
    if (llt.info() != Eigen::Success) continue;  // degenerate class: left out
    g.cholesky = llt.matrixL();
    g.log_det = 2.0 * g.cholesky.diagonal().array().log().sum();
    g.whitening = whiteningOf(g.cholesky);
    out.classes_.push_back(std::move(g));
  }
  if (out.classes_.empty()) {
    return absl::InvalidArgumentError("terrain density: no class has 2 or more training windows");
  }
  return out;
}

std::vector<double> TerrainDensity::score(const float* windows, int count) const {
  std::vector<double> out(static_cast<std::size_t>(count), std::numeric_limits<double>::infinity());
  if (count == 0) return out;
  const Eigen::MatrixXd x = signatures(windows, count, channels_, samples_);
  const Eigen::MatrixXd z =
      (x.colwise() - feature_mean_).array().colwise() / feature_scale_.array();
  for (const auto& g : classes_) {
    // L^-1 (z - mean) as a product with the stored inverse factor: a GEMM, not a solve.
    const Eigen::MatrixXd white = g.whitening * (z.colwise() - g.mean);
    const Eigen::VectorXd nll =
        0.5 * (white.colwise().squaredNorm().transpose().array() + g.log_det);
    for (int i = 0; i < count; ++i)
      out[static_cast<std::size_t>(i)] = std::min(out[static_cast<std::size_t>(i)], nll[i]);
  }
  return out;
}

absl::Status TerrainDensity::save(const std::string& path) const {
  DensityWriter out(path, "regolith-terrain-density");
  out.stream << channels_ << ' ' << samples_ << ' ' << feature_mean_.size() << ' '
             << classes_.size() << '\n';
  out.row(feature_mean_);
  out.row(feature_scale_);
  for (const auto& g : classes_) {
    out.stream << g.log_det << '\n';
    out.row(g.mean);
    out.factor(g.cholesky);
  }
  return out.finish();
}

absl::StatusOr<TerrainDensity> TerrainDensity::load(const std::string& path, int channels,
                                                    int samples) {
  DensityReader in(path);
  if (auto s = in.open("regolith-terrain-density"); !s.ok()) return s;
  const auto bad = [&](const std::string& why) { return in.bad(why); };
  auto& f = in.stream;
  long d = 0, k = 0;
  TerrainDensity out;
  if (!(f >> out.channels_ >> out.samples_ >> d >> k)) return bad("truncated header");
  if (out.channels_ != channels || out.samples_ != samples) {
    return bad(absl::StrCat("density of ", out.channels_, " channels x ", out.samples_,
                            " samples for a model reading ", channels, " x ", samples));
  }
  if (d != static_cast<long>(channels) * kSignaturePerChannel || k < 1 || k > 100000)
    return bad(absl::StrCat("dimensions ", d, " and classes ", k, " do not fit"));
  if (!in.vector(out.feature_mean_, d) || !in.vector(out.feature_scale_, d) ||
      !(out.feature_scale_.array() > 0).all())
    return bad("bad standardisation rows");
  for (long c = 0; c < k; ++c) {
    ClassGaussian g;
    if (!in.value(g.log_det) || !in.vector(g.mean, d))
      return bad(absl::StrCat("class ", c, ": bad mean"));
    if (!in.factor(g.cholesky, d))
      return bad(absl::StrCat("class ", c, ": bad or not positive definite factor"));
    g.whitening = whiteningOf(g.cholesky);
    out.classes_.push_back(std::move(g));
  }
  return out;
}

absl::StatusOr<FeatureDensity> FeatureDensity::fit(const FeatureMatrix& features,
                                                   const std::vector<std::int32_t>& labels,
                                                   int classes) {
  if (features.rows() == 0 || static_cast<std::size_t>(features.rows()) != labels.size()) {
    return absl::InvalidArgumentError("feature density: features and labels disagree");
  }
  const Eigen::MatrixXd f = features.cast<double>().transpose();  // [dims, rows]
  const auto d = f.rows();
  FeatureDensity out;
  std::vector<int> kept;
  for (int k = 0; k < classes; ++k) {
    if (std::count(labels.begin(), labels.end(), k) >= 2) kept.push_back(k);
  }
  if (kept.empty()) {
    return absl::InvalidArgumentError("feature density: no class has 2 or more rows");
  }
  out.means_.resize(d, static_cast<Eigen::Index>(kept.size()));
  Eigen::MatrixXd cov = Eigen::MatrixXd::Zero(d, d);
  Eigen::Index rows = 0;
  for (std::size_t j = 0; j < kept.size(); ++j) {
    std::vector<Eigen::Index> members;
    for (std::size_t i = 0; i < labels.size(); ++i)
      if (labels[i] == kept[j]) members.push_back(static_cast<Eigen::Index>(i));
    Eigen::MatrixXd fk(d, static_cast<Eigen::Index>(members.size()));
    for (std::size_t m = 0; m < members.size(); ++m)
      fk.col(static_cast<Eigen::Index>(m)) = f.col(members[m]);
    out.means_.col(static_cast<Eigen::Index>(j)) = fk.rowwise().mean();
    const Eigen::MatrixXd r = fk.colwise() - out.means_.col(static_cast<Eigen::Index>(j));
    cov += r * r.transpose();
    rows += fk.cols();
  }
  cov /= static_cast<double>(rows);
  // A small ridge: features that never vary (a dead channel) keep the covariance invertible.
  cov.diagonal().array() += 1e-6 * std::max(cov.trace() / static_cast<double>(d), 1e-12) + 1e-12;
  Eigen::LLT<Eigen::MatrixXd> llt(cov);
  if (llt.info() != Eigen::Success) {
    return absl::InvalidArgumentError("feature density: covariance not positive definite");
  }
  out.cholesky_ = llt.matrixL();
  out.whitening_ = whiteningOf(out.cholesky_);
  return out;
}

std::vector<double> FeatureDensity::score(const FeatureMatrix& features) const {
  std::vector<double> out(static_cast<std::size_t>(features.rows()),
                          std::numeric_limits<double>::infinity());
  const Eigen::MatrixXd f = features.cast<double>().transpose();
  for (Eigen::Index k = 0; k < means_.cols(); ++k) {
    const Eigen::MatrixXd white = whitening_ * (f.colwise() - means_.col(k));
    const Eigen::VectorXd half = 0.5 * white.colwise().squaredNorm().transpose();
    for (Eigen::Index i = 0; i < half.size(); ++i)
      out[static_cast<std::size_t>(i)] = std::min(out[static_cast<std::size_t>(i)], half[i]);
  }
  return out;
}

absl::Status FeatureDensity::save(const std::string& path) const {
  DensityWriter out(path, "regolith-feature-density");
  out.stream << cholesky_.rows() << ' ' << means_.cols() << '\n';
  for (Eigen::Index k = 0; k < means_.cols(); ++k) out.row(means_.col(k));
  out.factor(cholesky_);
  return out.finish();
}

absl::StatusOr<FeatureDensity> FeatureDensity::load(const std::string& path) {
  DensityReader in(path);
  if (auto s = in.open("regolith-feature-density"); !s.ok()) return s;
  const auto bad = [&](const std::string& why) { return in.bad(why); };
  long d = 0, k = 0;
  if (!(in.stream >> d >> k)) return bad("truncated header");
  if (d < 1 || d > 100000 || k < 1 || k > 100000)
    return bad(absl::StrCat(d, " features and ", k, " classes do not fit"));
  FeatureDensity out;
  out.means_.resize(d, k);
  for (long c = 0; c < k; ++c) {
    Eigen::VectorXd mean;
    if (!in.vector(mean, d)) return bad(absl::StrCat("class ", c, ": bad mean"));
    out.means_.col(c) = mean;
  }
  if (!in.factor(out.cholesky_, d)) return bad("bad or not positive definite covariance factor");
  out.whitening_ = whiteningOf(out.cholesky_);
  return out;
}
}  // namespace regolith::classifier
