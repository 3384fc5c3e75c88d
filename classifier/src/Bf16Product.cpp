// Natively compiled (classifier/CMakeLists.txt): AVX-512 BF16 where the build machine has it.
#include "Bf16Product.h"

#include <cstring>
#include <type_traits>

#include "RowGroups.h"

#if defined(__AVX512BF16__) && defined(__AVX512F__)
#include <immintrin.h>
#define REGOLITH_HAVE_BF16 1
#endif

namespace regolith::classifier::native {

namespace {

constexpr int kRowsPerBlock = 16;  // FP32 lanes of a 512-bit register
// A tile of up to 4 row blocks (RowGroups.h) x 6 columns: 24 sums, 4 rows' pairs and one broadcast
// in AVX-512's 32 registers, so nothing spills.
constexpr int kTileCols = 6;

std::uint16_t toBf16(float x) {
  std::uint32_t bits;
  std::memcpy(&bits, &x, sizeof bits);
  bits += 0x7fffu + ((bits >> 16) & 1u);  // to nearest, ties to even
  return static_cast<std::uint16_t>(bits >> 16);
}

#if defined(REGOLITH_HAVE_BF16)
template <int kBlocks, int kCols>
void tile(const std::uint16_t* a, std::size_t block_stride, int pairs, const std::uint16_t* b,
          std::ptrdiff_t pair_stride, std::ptrdiff_t col_stride, int rows_left, float* c,
          std::ptrdiff_t c_stride) {
  __m512 sum[kBlocks][kCols];
  for (int r = 0; r < kBlocks; ++r)
    for (int j = 0; j < kCols; ++j) sum[r][j] = _mm512_setzero_ps();
  for (int p = 0; p < pairs; ++p) {
    __m512bh rows[kBlocks];
    for (int r = 0; r < kBlocks; ++r) {
      rows[r] = reinterpret_cast<__m512bh>(_mm512_loadu_si512(a + r * block_stride + p * 32));
    }
    const std::uint16_t* bp = b + p * pair_stride;
    for (int j = 0; j < kCols; ++j) {
      std::int32_t pair;
      std::memcpy(&pair, bp + j * col_stride, sizeof pair);
      const __m512bh v = reinterpret_cast<__m512bh>(_mm512_set1_epi32(pair));
      for (int r = 0; r < kBlocks; ++r) sum[r][j] = _mm512_dpbf16_ps(sum[r][j], rows[r], v);
    }
  }
  for (int r = 0; r < kBlocks; ++r) {
    const int left = rows_left - r * kRowsPerBlock;
    const __mmask16 mask = left >= 16 ? 0xffff : static_cast<__mmask16>((1u << left) - 1);
    for (int j = 0; j < kCols; ++j) {
      _mm512_mask_storeu_ps(c + j * c_stride + r * kRowsPerBlock, mask, sum[r][j]);
    }
  }
}

template <int kBlocks>
void columns(const std::uint16_t* a, std::size_t block_stride, int pairs, const std::uint16_t* b,
             std::ptrdiff_t pair_stride, std::ptrdiff_t col_stride, int cols, int rows_left,
             float* c, std::ptrdiff_t c_stride) {
  int j = 0;
  for (; j + kTileCols <= cols; j += kTileCols) {
    tile<kBlocks, kTileCols>(a, block_stride, pairs, b + j * col_stride, pair_stride, col_stride,
                             rows_left, c + j * c_stride, c_stride);
  }
  const auto rest = [&](auto n) {
    tile<kBlocks, decltype(n)::value>(a, block_stride, pairs, b + j * col_stride, pair_stride,
                                      col_stride, rows_left, c + j * c_stride, c_stride);
  };
  switch (cols - j) {
    case 5:
      rest(std::integral_constant<int, 5>{});
      break;
    case 4:
      rest(std::integral_constant<int, 4>{});
      break;
    case 3:
      rest(std::integral_constant<int, 3>{});
      break;
    case 2:
      rest(std::integral_constant<int, 2>{});
      break;
    case 1:
      rest(std::integral_constant<int, 1>{});
      break;
    default:
      break;
  }
}
#endif

}  // namespace

bool bf16ProductSupported() {
#if defined(REGOLITH_HAVE_BF16)
  return true;
#else
  return false;
#endif
}

void toBf16(const float* x, std::size_t n, std::uint16_t* out) {
  std::size_t i = 0;
#if defined(REGOLITH_HAVE_BF16)
  for (; i + 16 <= n; i += 16) {
    const __m256bh v = _mm512_cvtneps_pbh(_mm512_loadu_ps(x + i));
    _mm256_storeu_si256(reinterpret_cast<__m256i*>(out + i), reinterpret_cast<__m256i>(v));
  }
#endif
  for (; i < n; ++i) out[i] = toBf16(x[i]);
}

void Bf16Matrix::pack(const float* a, int rows, int depth, std::ptrdiff_t row_stride,
                      std::ptrdiff_t depth_stride) {
  rows_ = rows, pairs_ = (depth + 1) / 2;
  const int blocks = (rows + kRowsPerBlock - 1) / kRowsPerBlock;
  packed_.assign(static_cast<std::size_t>(blocks) * pairs_ * 2 * kRowsPerBlock, 0);
  for (int r = 0; r < rows; ++r) {
    const std::size_t base =
        static_cast<std::size_t>(r / kRowsPerBlock) * pairs_ * 2 * kRowsPerBlock +
        (r % kRowsPerBlock) * 2;
    for (int k = 0; k < depth; ++k) {
      packed_[base + static_cast<std::size_t>(k / 2) * 2 * kRowsPerBlock + k % 2] =
          toBf16(a[r * row_stride + k * depth_stride]);
    }
  }
}

void Bf16Matrix::multiply(const std::uint16_t* b, std::ptrdiff_t pair_stride,
                          std::ptrdiff_t col_stride, int cols, float* c,
                          std::ptrdiff_t c_stride) const {
  const std::size_t block_stride = static_cast<std::size_t>(pairs_) * 2 * kRowsPerBlock;
#if defined(REGOLITH_HAVE_BF16)
  const int blocks = (rows_ + kRowsPerBlock - 1) / kRowsPerBlock;
  // Each group of row blocks sweeps all columns: its packed rows stay in cache, B streams past.
  forEachRowGroup(blocks, [&](auto size, int first) {
    columns<decltype(size)::value>(packed_.data() + first * block_stride, block_stride, pairs_, b,
                                   pair_stride, col_stride, cols, rows_ - first * kRowsPerBlock,
                                   c + first * kRowsPerBlock, c_stride);
  });
#else
  const auto value = [](std::uint16_t h) {
    const std::uint32_t bits = static_cast<std::uint32_t>(h) << 16;
    float f;
    std::memcpy(&f, &bits, sizeof f);
    return f;
  };
  for (int j = 0; j < cols; ++j) {
    for (int r = 0; r < rows_; ++r) {
      const std::size_t base =
          (r / kRowsPerBlock) * block_stride + static_cast<std::size_t>(r % kRowsPerBlock) * 2;
      float sum = 0;
      for (int p = 0; p < pairs_; ++p) {
        for (int h = 0; h < 2; ++h) {
          sum += value(packed_[base + static_cast<std::size_t>(p) * 2 * kRowsPerBlock + h]) *
                 value(b[p * pair_stride + j * col_stride + h]);
        }
      }
      c[j * c_stride + r] = sum;
    }
  }
#endif
}

}  // namespace regolith::classifier::native
