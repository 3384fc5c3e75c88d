// The waveform model behind novelty scores (Novelty.h): the principal subspace of known
// terrain's short patches, and each window's share of variation outside it.
#include <Eigen/Eigenvalues>
#include <algorithm>
#include <cmath>

#include "DensityFiles.h"
#include "absl/strings/str_cat.h"
#include "regolith/classifier/Novelty.h"

namespace regolith::classifier {
namespace {

constexpr const char* kMagic = "regolith-waveform-model";
constexpr int kMaxPatchValues = 512;  // keeps scoring a window under ~100 us (bench_data)
constexpr int kCompression = 8;       // the subspace keeps 1/8 of a patch's dimensions
constexpr long kMaxFitPatches = 60000;
constexpr long kChunkColumns = 4096;     // patches per product while fitting and scoring
constexpr double kResidualFloor = 1e-6;  // [normalised units^2]
constexpr double kVarianceFloor = 1e-3;  // a flat channel's variance reads as this

int patchStarts(int samples, int patch, int stride) { return (samples - patch) / stride + 1; }

// The patch of `window` ([channels, samples]) starting at sample t, channel-major, into `out`.
template <typename T>
void gatherPatch(const float* window, int channels, int samples, int patch, int t, T* out) {
  for (int c = 0; c < channels; ++c) {
    const float* x = window + static_cast<std::size_t>(c) * samples + t;
    for (int j = 0; j < patch; ++j) out[c * patch + j] = x[j];
  }
}

double channelVariance(const float* x, int samples) {
  double mean = 0, square = 0;
  for (int t = 0; t < samples; ++t) mean += x[t];
  mean /= samples;
  for (int t = 0; t < samples; ++t) square += (x[t] - mean) * (x[t] - mean);
  return square / samples;
}

}  // namespace

int WaveformModel::patchLength(int channels, int samples) {
  if (samples < 2) return samples;
  const int by_values = std::max(2, kMaxPatchValues / std::max(channels, 1));
  return std::clamp(samples / 6, 2, std::min(by_values, samples));
}

absl::StatusOr<WaveformModel> WaveformModel::fit(const WindowBatch& windows) {
  if (windows.count == 0 || windows.channels <= 0) {
    return absl::InvalidArgumentError("waveform model: no training windows");
  }
  if (windows.window < 4) {
    return absl::InvalidArgumentError(absl::StrCat("waveform model: windows of ", windows.window,
                                                   " samples; it needs 4 or more"));
  }
  WaveformModel m;
  m.channels_ = windows.channels;
  m.samples_ = windows.window;
  m.patch_ = patchLength(m.channels_, m.samples_);
  const int d = m.channels_ * m.patch_;
  // Non-overlapping patches of every `every`-th window, at most kMaxFitPatches of them.
  const int per_window = patchStarts(m.samples_, m.patch_, m.patch_);
  const long total = static_cast<long>(windows.count) * per_window;
  const int every = static_cast<int>(std::max(1L, (total + kMaxFitPatches - 1) / kMaxFitPatches));
  Eigen::VectorXd sum = Eigen::VectorXd::Zero(d);
  Eigen::MatrixXd scatter = Eigen::MatrixXd::Zero(d, d);
  Eigen::MatrixXd chunk(d, kChunkColumns);
  long used = 0, filled = 0;
  const auto flush = [&] {
    const auto block = chunk.leftCols(filled);
    sum += block.rowwise().sum();
    scatter.noalias() += block * block.transpose();
    used += filled;
    filled = 0;
  };
  for (int i = 0; i < windows.count; i += every) {
    for (int p = 0; p < per_window; ++p) {
      gatherPatch(windows.window_data(i), m.channels_, m.samples_, m.patch_, p * m.patch_,
                  chunk.col(filled++).data());
      if (filled == kChunkColumns) flush();
    }
  }
  flush();
  m.mean_ = sum / static_cast<double>(used);
  const Eigen::MatrixXd covariance =
      scatter / static_cast<double>(used) - m.mean_ * m.mean_.transpose();
  Eigen::SelfAdjointEigenSolver<Eigen::MatrixXd> solver(covariance);
  if (solver.info() != Eigen::Success) {
    return absl::InvalidArgumentError("waveform model: the patch covariance has no eigenbasis");
  }
  const int k = std::max(1, d / kCompression);
  m.basis_ = solver.eigenvectors().rightCols(k).rowwise().reverse();  // largest first
  m.deriveScoringCopies();
  return m;
}

void WaveformModel::deriveScoringCopies() {
  // Single precision: the products are most of a served window's novelty cost, and the score
  // is a log ratio that needs no more.
  mean_f_ = mean_.cast<float>();
  basis_f_ = basis_.cast<float>();
}

std::vector<double> WaveformModel::score(const float* windows, int count) const {
  std::vector<double> out(static_cast<std::size_t>(count), 0.0);
  const int d = channels_ * patch_;
  const int stride = std::max(1, patch_ / 2);
  const int per_window = patchStarts(samples_, patch_, stride);
  const int windows_per_chunk = std::max(1, static_cast<int>(kChunkColumns / per_window));
  const std::size_t window_values = static_cast<std::size_t>(channels_) * samples_;
  Eigen::MatrixXf patches(d, static_cast<Eigen::Index>(windows_per_chunk) * per_window);
  for (int first = 0; first < count; first += windows_per_chunk) {
    const int n = std::min(windows_per_chunk, count - first);
    for (int w = 0; w < n; ++w)
      for (int p = 0; p < per_window; ++p)
        gatherPatch(windows + (first + w) * window_values, channels_, samples_, patch_, p * stride,
                    patches.col(w * per_window + p).data());
    auto block = patches.leftCols(static_cast<Eigen::Index>(n) * per_window);
    block.colwise() -= mean_f_;
    const Eigen::MatrixXf residual = block - basis_f_ * (basis_f_.transpose() * block);
    for (int w = 0; w < n; ++w) {
      const float* window = windows + (first + w) * window_values;
      double total = 0;
      for (int c = 0; c < channels_; ++c) {
        const double unexplained =
            residual.block(c * patch_, w * per_window, patch_, per_window).squaredNorm() /
            (static_cast<double>(patch_) * per_window);
        total +=
            std::log(unexplained + kResidualFloor) -
            std::log(channelVariance(window + static_cast<std::size_t>(c) * samples_, samples_) +
                     kVarianceFloor);
      }
      out[static_cast<std::size_t>(first + w)] = total;
    }
  }
  return out;
}

absl::Status WaveformModel::save(const std::string& path) const {
  DensityWriter out(path, kMagic);
  out.stream << channels_ << ' ' << samples_ << ' ' << patch_ << ' ' << basis_.cols() << '\n';
  out.row(mean_);
  for (Eigen::Index r = 0; r < basis_.rows(); ++r) out.row(basis_.row(r));
  return out.finish();
}

absl::StatusOr<WaveformModel> WaveformModel::load(const std::string& path, int channels,
                                                  int samples) {
  DensityReader in(path);
  if (auto s = in.open(kMagic); !s.ok()) return s;
  WaveformModel m;
  long k = 0;
  if (!(in.stream >> m.channels_ >> m.samples_ >> m.patch_ >> k)) return in.bad("truncated header");
  if (m.channels_ != channels || m.samples_ != samples) {
    return in.bad(absl::StrCat("waveform model of ", m.channels_, " channels x ", m.samples_,
                               " samples for a model reading ", channels, " x ", samples));
  }
  const long d = static_cast<long>(m.channels_) * m.patch_;
  if (m.patch_ < 2 || m.patch_ > m.samples_ || k < 1 || k > d) {
    return in.bad(absl::StrCat("patch ", m.patch_, " and components ", k, " do not fit"));
  }
  if (!in.vector(m.mean_, d)) return in.bad("bad patch mean");
  m.basis_.resize(d, k);
  for (long r = 0; r < d; ++r)
    for (long c = 0; c < k; ++c)
      if (!in.value(m.basis_(r, c))) return in.bad(absl::StrCat("basis row ", r, ": bad value"));
  m.deriveScoringCopies();
  return m;
}

}  // namespace regolith::classifier
