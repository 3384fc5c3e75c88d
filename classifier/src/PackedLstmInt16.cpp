// The int16 recurrent product of PackedLstm (see PackedLstm.h), written for AVX2's VPMADDWD:
// eight units of one gate per register, two recurrent inputs per 32-bit lane.
#include <algorithm>
#include <cmath>
#include <cstring>

#include "PackedLstm.h"

#if defined(__AVX2__) && defined(__FMA__)
#include <immintrin.h>
#endif

namespace regolith::classifier::native {

#if defined(__AVX2__) && defined(__FMA__)
namespace {

constexpr int kLanes16 = 8;   // int32 sums per register
constexpr int kTileRows = 2;  // 8 sums + 4 weight registers + 2 broadcasts fit 16 registers

// The largest magnitude for weights and h such that `pairs` VPMADDWD sums cannot overflow.
int quantLimit(int pairs) {
  const double limit = std::floor(std::sqrt(2147483647.0 / (2.0 * pairs)));
  return static_cast<int>(std::min(limit, 32767.0));
}

__m256 sigmoid(__m256 x) {
  const __m256 half = _mm256_set1_ps(0.5f);
  return _mm256_fmadd_ps(half, Eigen::internal::ptanh(_mm256_mul_ps(half, x)), half);
}

// One group of 8 units for kRows rows: int32 sums of w_q h_q, scaled to float and added to the
// bias, then the input product in FP32 (w_x: [c][gate][lane]), then the cell update. h_q
// rows are `stride` int16 apart; x_t is row `row`'s input at this step, the next rows
// `x_stride` apart.
template <int kRows>
void cellTile(const std::int16_t* w, int pairs, const float* scale, const float* bias,
              const float* w_x, int in, const float* x_t, std::size_t x_stride,
              const std::int16_t* h_prev, std::int16_t* h_next_q, float* h_next, float* c,
              int stride, int offset, float h_limit, int row) {
  __m256i sums[4][kRows];
  for (auto& gate : sums) {
    for (auto& a : gate) a = _mm256_setzero_si256();
  }
#pragma GCC unroll 4
  for (int k = 0; k < pairs; ++k) {
    const auto* wk = reinterpret_cast<const __m256i*>(w + static_cast<std::size_t>(k) * 4 * 16);
    const __m256i wi = _mm256_loadu_si256(wk), wf = _mm256_loadu_si256(wk + 1);
    const __m256i wg = _mm256_loadu_si256(wk + 2), wo = _mm256_loadu_si256(wk + 3);
    for (int r = 0; r < kRows; ++r) {
      std::int32_t pair;
      std::memcpy(&pair, h_prev + static_cast<std::size_t>(row + r) * stride + 2 * k, 4);
      const __m256i hk = _mm256_set1_epi32(pair);
      sums[0][r] = _mm256_add_epi32(sums[0][r], _mm256_madd_epi16(wi, hk));
      sums[1][r] = _mm256_add_epi32(sums[1][r], _mm256_madd_epi16(wf, hk));
      sums[2][r] = _mm256_add_epi32(sums[2][r], _mm256_madd_epi16(wg, hk));
      sums[3][r] = _mm256_add_epi32(sums[3][r], _mm256_madd_epi16(wo, hk));
    }
  }
  __m256 acc[4][kRows];
  for (int g = 0; g < 4; ++g) {
    const __m256 s = _mm256_loadu_ps(scale + 8 * g), b = _mm256_loadu_ps(bias + 8 * g);
    for (int r = 0; r < kRows; ++r)
      acc[g][r] = _mm256_fmadd_ps(_mm256_cvtepi32_ps(sums[g][r]), s, b);
  }
#pragma GCC unroll 4
  for (int k = 0; k < in; ++k) {
    const float* wk = w_x + static_cast<std::size_t>(k) * 4 * 8;
    const __m256 wi = _mm256_loadu_ps(wk), wf = _mm256_loadu_ps(wk + 8);
    const __m256 wg = _mm256_loadu_ps(wk + 16), wo = _mm256_loadu_ps(wk + 24);
    for (int r = 0; r < kRows; ++r) {
      const __m256 xk = _mm256_set1_ps(x_t[r * x_stride + k]);
      acc[0][r] = _mm256_fmadd_ps(wi, xk, acc[0][r]);
      acc[1][r] = _mm256_fmadd_ps(wf, xk, acc[1][r]);
      acc[2][r] = _mm256_fmadd_ps(wg, xk, acc[2][r]);
      acc[3][r] = _mm256_fmadd_ps(wo, xk, acc[3][r]);
    }
  }
  const __m256 limit = _mm256_set1_ps(h_limit);
  for (int r = 0; r < kRows; ++r) {
    const std::size_t at = static_cast<std::size_t>(row + r) * stride + offset;
    const __m256 cell =
        _mm256_fmadd_ps(sigmoid(acc[1][r]), _mm256_loadu_ps(c + at),
                        _mm256_mul_ps(sigmoid(acc[0][r]), Eigen::internal::ptanh(acc[2][r])));
    _mm256_storeu_ps(c + at, cell);
    const __m256 h = _mm256_mul_ps(sigmoid(acc[3][r]), Eigen::internal::ptanh(cell));
    _mm256_storeu_ps(h_next + at, h);
    const __m256i q = _mm256_cvtps_epi32(_mm256_mul_ps(h, limit));  // rounds to nearest
    _mm_storeu_si128(reinterpret_cast<__m128i*>(h_next_q + at),
                     _mm_packs_epi32(_mm256_castsi256_si128(q), _mm256_extracti128_si256(q, 1)));
  }
}

}  // namespace

// With AVX-512 the FP32 kernel's registers hold 16 lanes, as many multiply-adds per instruction
// as this 8-lane VPMADDWD kernel, without its quantisation: measured on a Zen 5 EPYC, the
// paper's CNN-LSTM took 1.68 ms per window with it and 1.39 ms without. So it runs only where
// the vectors are 256 bits wide.
bool PackedLstm::int16Supported() {
#if defined(__AVX512F__)
  return false;
#else
  return true;
#endif
}

void PackedLstm::packInt16(const float* w_hh) {
  const int pairs = (units_ + 1) / 2, limit = quantLimit(pairs);
  w_hh_q_.assign(static_cast<std::size_t>(groups_) * pairs * 4 * kLanes16 * 2, 0);
  row_scale_.assign(padded_, 0.f);
  h_scale_ = static_cast<float>(limit);
  for (int gate = 0; gate < 4; ++gate) {
    for (int unit = 0; unit < units_; ++unit) {
      const int group = unit / kLanes16, lane = unit % kLanes16;
      const float* source = w_hh + static_cast<std::size_t>(gate * units_ + unit) * units_;
      float largest = 0;
      for (int k = 0; k < units_; ++k) largest = std::max(largest, std::abs(source[k]));
      const float step = largest > 0 ? largest / limit : 1.f;
      row_scale_[(group * 4 + gate) * kLanes16 + lane] = step / h_scale_;
      for (int k = 0; k < units_; ++k) {
        const std::size_t at =
            ((((static_cast<std::size_t>(group) * pairs + k / 2) * 4 + gate) * kLanes16 + lane) *
             2) +
            k % 2;
        w_hh_q_[at] = static_cast<std::int16_t>(std::lround(source[k] / step));
      }
    }
  }
}

void PackedLstm::runInt16(const float* x, int rows, int steps, float* final_h,
                          float* sequence) const {
  const int pairs = (units_ + 1) / 2, stride = groups_ * kLanes16;
  // Padded units have zero weights and bias: their c and h stay 0, and their h_q is 0 for the
  // pair that reads one past the last unit.
  std::vector<std::int16_t> q0(static_cast<std::size_t>(stride) * rows, 0), q1(q0);
  std::vector<float> h(static_cast<std::size_t>(stride) * rows, 0.f), c(h);
  std::int16_t* h_prev = q0.data();
  std::int16_t* h_next = q1.data();
  const std::size_t x_stride = static_cast<std::size_t>(steps) * in_;
  for (int t = 0; t < steps; ++t) {
    for (int group = 0; group < groups_; ++group) {
      const std::int16_t* w = w_hh_q_.data() + static_cast<std::size_t>(group) * pairs * 4 * 16;
      const float* scale = row_scale_.data() + group * 4 * kLanes16;
      const float* bias = bias_.data() + group * 4 * kLanes16;
      const float* w_x = w_.data() + static_cast<std::size_t>(group) * in_ * 4 * kLanes16;
      const int offset = group * kLanes16;
      int row = 0;
      for (; row + kTileRows <= rows; row += kTileRows) {
        cellTile<kTileRows>(w, pairs, scale, bias, w_x, in_, x + row * x_stride + t * in_, x_stride,
                            h_prev, h_next, h.data(), c.data(), stride, offset, h_scale_, row);
      }
      for (; row < rows; ++row) {
        cellTile<1>(w, pairs, scale, bias, w_x, in_, x + row * x_stride + t * in_, x_stride, h_prev,
                    h_next, h.data(), c.data(), stride, offset, h_scale_, row);
      }
    }
    if (sequence) {
      copyHidden(h.data(), stride, rows, sequence + t * units_,
                 static_cast<std::size_t>(steps) * units_);
    }
    std::swap(h_prev, h_next);
  }
  if (final_h) copyHidden(h.data(), stride, rows, final_h, units_);
}

#else  // no 16-bit multiply-add in this build: the constructor keeps FP32, so these never run

bool PackedLstm::int16Supported() { return false; }
void PackedLstm::packInt16(const float*) {}
void PackedLstm::runInt16(const float*, int, int, float*, float*) const {}

#endif

}  // namespace regolith::classifier::native
