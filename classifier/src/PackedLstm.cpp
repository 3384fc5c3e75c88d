#include "PackedLstm.h"

#include <algorithm>

namespace regolith::classifier::native {
namespace {

using Packet = Eigen::internal::packet_traits<float>::type;
constexpr int kLanes = Eigen::internal::packet_traits<float>::size;
// Rows per register tile: 4 gates x kTileRows accumulators, plus 4 weight registers, must fit
// the register file (16 registers of 8 lanes, 32 of 16).
constexpr int kTileRows = kLanes >= 16 ? 4 : 2;
constexpr int kInt16Lanes = 8;  // the int16 kernel's groups (PackedLstmInt16.cpp)

Packet sigmoid(const Packet& x) {
  const Packet half = Eigen::internal::pset1<Packet>(0.5f);
  return Eigen::internal::pmadd(half, Eigen::internal::ptanh(Eigen::internal::pmul(half, x)), half);
}

// acc[gate][r] += sum_k w[k][gate] * v_r[k] for kRows vectors v_r that lie `stride` apart.
template <int kRows>
void accumulate(Packet (&acc)[4][kRows], const float* w, const float* v, std::size_t stride,
                int count) {
  using namespace Eigen::internal;
#pragma GCC unroll 4
  for (int k = 0; k < count; ++k) {
    const float* wk = w + static_cast<std::size_t>(k) * 4 * kLanes;
    const Packet wi = ploadu<Packet>(wk), wf = ploadu<Packet>(wk + kLanes);
    const Packet wg = ploadu<Packet>(wk + 2 * kLanes), wo = ploadu<Packet>(wk + 3 * kLanes);
    for (int r = 0; r < kRows; ++r) {
      const Packet vk = pset1<Packet>(v[r * stride + k]);
      acc[0][r] = pmadd(wi, vk, acc[0][r]);
      acc[1][r] = pmadd(wf, vk, acc[1][r]);
      acc[2][r] = pmadd(wg, vk, acc[2][r]);
      acc[3][r] = pmadd(wo, vk, acc[3][r]);
    }
  }
}

// The cell for kRows rows starting at `row` and one group of units: gates = bias + W_hh h +
// W_ih x_t, then c and h in registers. h_prev/h_next/c are [rows][padded units]; x_t is row
// `row`'s input at this step, the next rows' `x_stride` apart.
template <int kRows>
void cellTile(const float* w, const float* bias, int units, int in, const float* x_t,
              std::size_t x_stride, const float* h_prev, float* h_next, float* c, int padded_units,
              int group, int row) {
  using namespace Eigen::internal;
  Packet acc[4][kRows];
  for (int r = 0; r < kRows; ++r) {
    for (int gate = 0; gate < 4; ++gate) acc[gate][r] = ploadu<Packet>(bias + gate * kLanes);
  }
  accumulate<kRows>(acc, w, h_prev + static_cast<std::size_t>(row) * padded_units, padded_units,
                    units);
  accumulate<kRows>(acc, w + static_cast<std::size_t>(units) * 4 * kLanes, x_t, x_stride, in);
  for (int r = 0; r < kRows; ++r) {
    const std::size_t at = static_cast<std::size_t>(row + r) * padded_units + group * kLanes;
    const Packet i = sigmoid(acc[0][r]), f = sigmoid(acc[1][r]), o = sigmoid(acc[3][r]);
    const Packet g = ptanh(acc[2][r]);
    const Packet cell = pmadd(f, ploadu<Packet>(c + at), pmul(i, g));
    pstoreu(c + at, cell);
    pstoreu(h_next + at, pmul(o, ptanh(cell)));
  }
}

}  // namespace

PackedLstm::PackedLstm(const float* w_ih, const float* w_hh, const float* b_ih, const float* b_hh,
                       int in, int units, Precision precision)
    : in_(in),
      units_(units),
      int16_(precision == Precision::kInt16 && int16Supported()),
      lanes_(int16_ ? kInt16Lanes : kLanes),
      groups_((units + lanes_ - 1) / lanes_),
      padded_(4 * groups_ * lanes_) {
  // Packed row (group * 4 + gate) * lanes + lane holds LibTorch's row gate * u + unit; the
  // weights of a group are [k][gate][lane] over k = the u recurrent inputs, then the inputs
  // (only the inputs in the int16 form, whose recurrent part is packed apart).
  bias_.assign(padded_, 0.f);
  const int recurrent = int16_ ? 0 : units, inputs = recurrent + in;
  w_.assign(static_cast<std::size_t>(groups_) * inputs * 4 * lanes_, 0.f);
  for (int gate = 0; gate < 4; ++gate) {
    for (int unit = 0; unit < units; ++unit) {
      const int group = unit / lanes_, lane = unit % lanes_, source = gate * units + unit;
      bias_[(group * 4 + gate) * lanes_ + lane] = b_ih[source] + b_hh[source];
      const auto at = [&](int k) {
        return ((static_cast<std::size_t>(group) * inputs + k) * 4 + gate) * lanes_ + lane;
      };
      for (int k = 0; k < recurrent; ++k) w_[at(k)] = w_hh[source * units + k];
      for (int c = 0; c < in; ++c) w_[at(recurrent + c)] = w_ih[source * in + c];
    }
  }
  if (int16_) packInt16(w_hh);
}

void PackedLstm::run(const float* x, int rows, int steps, float* final_h, float* sequence) const {
  if (int16_) {
    runInt16(x, rows, steps, final_h, sequence);
    return;
  }
  // Padded units have zero weights and bias: their c and h stay 0 and are never read.
  const int padded_units = groups_ * kLanes;
  std::vector<float> h0(static_cast<std::size_t>(padded_units) * rows, 0.f), h1(h0), c(h0);
  float* h_prev = h0.data();
  float* h_next = h1.data();
  const std::size_t x_stride = static_cast<std::size_t>(steps) * in_;
  const std::size_t group_weights = static_cast<std::size_t>(units_ + in_) * 4 * kLanes;
  for (int t = 0; t < steps; ++t) {
    for (int group = 0; group < groups_; ++group) {
      const float* w = w_.data() + group * group_weights;
      const float* bias = bias_.data() + group * 4 * kLanes;
      int row = 0;
      for (; row + kTileRows <= rows; row += kTileRows) {
        cellTile<kTileRows>(w, bias, units_, in_, x + row * x_stride + t * in_, x_stride, h_prev,
                            h_next, c.data(), padded_units, group, row);
      }
      for (; row < rows; ++row) {
        cellTile<1>(w, bias, units_, in_, x + row * x_stride + t * in_, x_stride, h_prev, h_next,
                    c.data(), padded_units, group, row);
      }
    }
    if (sequence) {
      copyHidden(h_next, padded_units, rows, sequence + t * units_,
                 static_cast<std::size_t>(steps) * units_);
    }
    std::swap(h_prev, h_next);
  }
  if (final_h) copyHidden(h_prev, padded_units, rows, final_h, units_);
}

void PackedLstm::copyHidden(const float* h, int stride, int rows, float* dst,
                            std::size_t dst_stride) const {
  for (int r = 0; r < rows; ++r) {
    const float* src = h + static_cast<std::size_t>(r) * stride;
    std::copy(src, src + units_, dst + r * dst_stride);
  }
}

}  // namespace regolith::classifier::native
