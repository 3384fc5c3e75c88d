#pragma once
// The fast path's dropout masks and the conv block's element-wise tail (FastInference.cpp).
// Natively compiled: include only from natively compiled files.

#include <algorithm>
#include <cstddef>
#include <cstdint>

namespace regolith::classifier::native {

inline std::uint64_t splitmix64(std::uint64_t& state) {
  std::uint64_t z = (state += 0x9e3779b97f4a7c15ULL);
  z = (z ^ (z >> 30)) * 0xbf58476d1ce4e5b9ULL;
  z = (z ^ (z >> 27)) * 0x94d049bb133111ebULL;
  return z ^ (z >> 31);
}

// Inverted dropout keys each mask with one draw from the caller's state; element i is kept
// when the top 16 bits of a counter hash (murmur3's finaliser) reach the threshold.
// Independent per element, so the loops run in vector lanes.
struct DropoutKey {
  std::uint32_t low = 0, high = 0;
  explicit DropoutKey(std::uint64_t& state) {
    const std::uint64_t key = splitmix64(state);
    low = static_cast<std::uint32_t>(key), high = static_cast<std::uint32_t>(key >> 32);
  }
  std::uint32_t draw(std::uint32_t i) const {
    std::uint32_t h = i * 0x9e3779b9u + low;
    h ^= h >> 16;
    h *= 0x85ebca6bu;
    h ^= high;
    h ^= h >> 13;
    h *= 0xc2b2ae35u;
    h ^= h >> 16;
    return h >> 16;
  }
};

// Inverted-dropout multipliers (0 or 1/(1-p)) for elements 0 .. count - 1 of one mask.
inline void dropoutMultipliers(float* multipliers, int count, std::uint32_t threshold,
                               float keep_scale, const DropoutKey& key) {
  for (int i = 0; i < count; ++i) {
    multipliers[i] = key.draw(static_cast<std::uint32_t>(i)) >= threshold ? keep_scale : 0.f;
  }
}

inline void applyDropout(float* values, int count, std::uint32_t threshold, float keep_scale,
                         std::uint64_t& state) {
  const DropoutKey key(state);
  for (int i = 0; i < count; ++i) {
    values[i] *= key.draw(static_cast<std::uint32_t>(i)) >= threshold ? keep_scale : 0.f;
  }
}

// A conv block's element-wise tail in one pass over z [filters, length] (column-major): bias,
// dropout when `multipliers` is given (one per element of z), folded batch norm, ReLU, max
// pool. The multipliers come from a separate pass because their hash vectorises over the
// whole row, not over a column of `filters` values with a scalar remainder.
inline void biasNormPool(const float* z, const float* multipliers, int filters, int pool,
                         int out_length, const float* bias, const float* scale, const float* shift,
                         float* out) {
  for (int t = 0; t < out_length; ++t) {
    float* o = out + static_cast<std::size_t>(t) * filters;
    for (int j = 0; j < pool; ++j) {
      const std::size_t column = static_cast<std::size_t>(t * pool + j) * filters;
      const float* zc = z + column;
      const float* m = multipliers ? multipliers + column : nullptr;
      for (int f = 0; f < filters; ++f) {
        float v = zc[f] + bias[f];
        if (m) v *= m[f];
        v = std::max(v * scale[f] + shift[f], 0.f);
        o[f] = j == 0 ? v : std::max(o[f], v);
      }
    }
  }
}

}  // namespace regolith::classifier::native
