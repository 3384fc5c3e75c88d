#include "Int16Product.h"

#include <algorithm>
#include <cmath>
#include <cstring>
#include <type_traits>

#include "RowGroups.h"

#if defined(__AVX2__)
#include <immintrin.h>
#endif

namespace regolith::classifier::native {
namespace {

constexpr int kRowsPerBlock = 8;  // int32 sums per register
// A tile is up to 4 row blocks (RowGroups.h) x 2 columns: 8 sums, 4 weight registers, a broadcast
// and the product before its add fit AVX2's 16 registers without spilling (3 x 4 spilled: 45
// against 56-63 G multiply-adds/s measured on this VM's Zen 3 for the paper's layers).
constexpr int kTileCols = 2;

#if defined(__AVX2__)
template <int kBlocks, int kCols>
void tile(const std::int16_t* w, std::size_t block_stride, int pairs, const std::int16_t* b,
          std::size_t b_stride, const float* scales, int rows_left, const float* b_scales, float* c,
          std::size_t c_stride) {
  __m256i sums[kBlocks][kCols];
  for (auto& block : sums) {
    for (auto& s : block) s = _mm256_setzero_si256();
  }
#pragma GCC unroll 2
  for (int k = 0; k < pairs; ++k) {
    __m256i wk[kBlocks];
    for (int i = 0; i < kBlocks; ++i) {
      wk[i] = _mm256_loadu_si256(reinterpret_cast<const __m256i*>(
          w + i * block_stride + static_cast<std::size_t>(k) * 16));
    }
    for (int j = 0; j < kCols; ++j) {
      std::int32_t pair;
      std::memcpy(&pair, b + j * b_stride + 2 * k, sizeof pair);
      const __m256i bk = _mm256_set1_epi32(pair);
      for (int i = 0; i < kBlocks; ++i)
        sums[i][j] = _mm256_add_epi32(sums[i][j], _mm256_madd_epi16(wk[i], bk));
    }
  }
  for (int i = 0; i < kBlocks; ++i) {
    const __m256 row_scales = _mm256_loadu_ps(scales + i * kRowsPerBlock);
    const int live = std::min(kRowsPerBlock, rows_left - i * kRowsPerBlock);
    const __m256i mask =
        _mm256_cmpgt_epi32(_mm256_set1_epi32(live), _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
    for (int j = 0; j < kCols; ++j) {
      const __m256 scale = _mm256_mul_ps(row_scales, _mm256_set1_ps(b_scales[j]));
      const __m256 v = _mm256_mul_ps(_mm256_cvtepi32_ps(sums[i][j]), scale);
      float* out = c + j * c_stride + i * kRowsPerBlock;
      if (live == kRowsPerBlock) {
        _mm256_storeu_ps(out, v);
      } else {
        _mm256_maskstore_ps(out, mask, v);
      }
    }
  }
}

template <int kBlocks>
void columns(const std::int16_t* w, std::size_t block_stride, int pairs, const std::int16_t* b,
             std::size_t b_stride, int cols, const float* scales, int rows_left,
             const float* b_scales, float* c, std::size_t c_stride, int j) {
  if (cols - j == 1) {
    tile<kBlocks, 1>(w, block_stride, pairs, b + j * b_stride, b_stride, scales, rows_left,
                     b_scales + j, c + j * c_stride, c_stride);
  } else {
    tile<kBlocks, kTileCols>(w, block_stride, pairs, b + j * b_stride, b_stride, scales, rows_left,
                             b_scales + j, c + j * c_stride, c_stride);
  }
}
#endif

}  // namespace

bool int16ProductSupported() {
#if defined(__AVX2__)
  return true;
#else
  return false;
#endif
}

float quantizeInt16(const float* x, std::size_t n, int limit, std::int16_t* out) {
  float largest = 0;
  std::size_t i = 0;
#if defined(__AVX2__)
  // Vector loops with a masked tail: the transform's columns are short (63 values for the
  // paper's layer), where a scalar remainder cost as much as the rest.
  const std::size_t tail = n % 8;
  const __m256i tail_mask = _mm256_cmpgt_epi32(_mm256_set1_epi32(static_cast<int>(tail)),
                                               _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7));
  const __m256 sign = _mm256_set1_ps(-0.f);
  __m256 m = _mm256_setzero_ps();
  for (; i + 8 <= n; i += 8) m = _mm256_max_ps(m, _mm256_andnot_ps(sign, _mm256_loadu_ps(x + i)));
  if (tail > 0) {
    m = _mm256_max_ps(m, _mm256_andnot_ps(sign, _mm256_maskload_ps(x + i, tail_mask)));
  }
  const __m128 half = _mm_max_ps(_mm256_castps256_ps128(m), _mm256_extractf128_ps(m, 1));
  const __m128 quarter = _mm_max_ps(half, _mm_movehl_ps(half, half));
  largest = _mm_cvtss_f32(_mm_max_ss(quarter, _mm_shuffle_ps(quarter, quarter, 1)));
  const float scale = largest > 0 ? largest / static_cast<float>(limit) : 1.f;
  const __m256 inverse = _mm256_set1_ps(1.f / scale);
  const auto eight = [&](__m256 v) {  // 8 values to int16, rounded to nearest
    const __m256i q = _mm256_cvtps_epi32(_mm256_mul_ps(v, inverse));
    return _mm_packs_epi32(_mm256_castsi256_si128(q), _mm256_extracti128_si256(q, 1));
  };
  for (i = 0; i + 8 <= n; i += 8) {
    _mm_storeu_si128(reinterpret_cast<__m128i*>(out + i), eight(_mm256_loadu_ps(x + i)));
  }
  if (tail > 0) {
    alignas(16) std::int16_t last[8];
    _mm_store_si128(reinterpret_cast<__m128i*>(last), eight(_mm256_maskload_ps(x + i, tail_mask)));
    std::memcpy(out + i, last, tail * sizeof(std::int16_t));
  }
  return scale;
#else
  for (; i < n; ++i) largest = std::max(largest, std::abs(x[i]));
  const float scale = largest > 0 ? largest / static_cast<float>(limit) : 1.f;
  for (i = 0; i < n; ++i) out[i] = static_cast<std::int16_t>(std::nearbyint(x[i] / scale));
  return scale;
#endif
}

Int16Weights::Int16Weights(const float* weight, int rows, int depth, int activation_limit)
    : rows_(rows), pairs_((depth + 1) / 2), limit_(activation_limit) {
  const int blocks = (rows + kRowsPerBlock - 1) / kRowsPerBlock;
  packed_.assign(static_cast<std::size_t>(blocks) * pairs_ * 2 * kRowsPerBlock, 0);
  scales_.assign(static_cast<std::size_t>(blocks) * kRowsPerBlock, 1.f);
  for (int r = 0; r < rows; ++r) {
    const float* row = weight + static_cast<std::size_t>(r) * depth;
    // No sum can overflow when limit * sum_k |w_q(k)| fits in int32: the row's scale is the
    // coarser of 15 bits for its largest weight and what that bound leaves its L1 norm
    // (rounding adds at most 1/2 per weight).
    double largest = 0, l1 = 0;
    for (int k = 0; k < depth; ++k) {
      largest = std::max(largest, std::abs(static_cast<double>(row[k])));
      l1 += std::abs(static_cast<double>(row[k]));
    }
    const double budget = 2147483647.0 / limit_ - 0.5 * depth - 1;
    const float scale =
        largest > 0 ? static_cast<float>(std::max(largest / 32767.0, l1 / budget)) : 1.f;
    scales_[r] = scale;
    const int block = r / kRowsPerBlock, lane = r % kRowsPerBlock;
    for (int k = 0; k < depth; ++k) {
      const std::size_t at =
          ((static_cast<std::size_t>(block) * pairs_ + k / 2) * kRowsPerBlock + lane) * 2 + k % 2;
      packed_[at] = static_cast<std::int16_t>(std::nearbyint(row[k] / scale));
    }
  }
}

void Int16Weights::multiply(const std::int16_t* b, std::size_t b_stride, int cols,
                            const float* b_scales, float* c, std::size_t c_stride) const {
  const int blocks = (rows_ + kRowsPerBlock - 1) / kRowsPerBlock;
  const std::size_t block_stride = static_cast<std::size_t>(pairs_) * 2 * kRowsPerBlock;
#if defined(__AVX2__)
  for (int j = 0; j < cols; j += kTileCols) {
    forEachRowGroup(blocks, [&](auto size, int first) {
      columns<decltype(size)::value>(packed_.data() + first * block_stride, block_stride, pairs_, b,
                                     b_stride, cols, scales_.data() + first * kRowsPerBlock,
                                     rows_ - first * kRowsPerBlock, b_scales,
                                     c + first * kRowsPerBlock, c_stride, j);
    });
  }
#else
  for (int j = 0; j < cols; ++j) {
    for (int r = 0; r < rows_; ++r) {
      const int block = r / kRowsPerBlock, lane = r % kRowsPerBlock;
      std::int64_t sum = 0;
      for (int k = 0; k < 2 * pairs_; ++k) {
        const std::size_t at = block * block_stride + (k / 2 * kRowsPerBlock + lane) * 2 + k % 2;
        sum += static_cast<std::int64_t>(packed_[at]) * b[j * b_stride + k];
      }
      c[j * c_stride + r] = static_cast<float>(sum) * scales_[r] * b_scales[j];
    }
  }
#endif
}

}  // namespace regolith::classifier::native
