#include "PackedLstm.h"

#include <algorithm>

namespace regolith::classifier::native {
namespace {

using Packet = Eigen::internal::packet_traits<float>::type;
constexpr int kLanes = Eigen::internal::packet_traits<float>::size;
// Rows per register tile: 4 gates x kTileRows accumulators, plus 4 weight registers, must fit
// the register file (16 registers of 8 lanes, 32 of 16).
constexpr int kTileRows = kLanes >= 16 ? 4 : 2;

Packet sigmoid(const Packet& x) {
  const Packet half = Eigen::internal::pset1<Packet>(0.5f);
  return Eigen::internal::pmadd(half, Eigen::internal::ptanh(Eigen::internal::pmul(half, x)), half);
}

// The cell for `tile` rows starting at `row` and one group of units: gates = pre + W_hh h,
// then c and h in registers. h_prev/h_next/c are [padded units, rows] column-major.
template <int kRows>
void cellTile(const float* w, const float* pre, std::size_t pre_stride, const float* h_prev,
              float* h_next, float* c, int units, int padded_units, int group, int row) {
  using namespace Eigen::internal;
  Packet acc[4][kRows];
  for (int r = 0; r < kRows; ++r) {
    for (int gate = 0; gate < 4; ++gate) {
      acc[gate][r] = ploadu<Packet>(pre + (row + r) * pre_stride + gate * kLanes);
    }
  }
  for (int k = 0; k < units; ++k) {
    const float* wk = w + static_cast<std::size_t>(k) * 4 * kLanes;
    const Packet wi = ploadu<Packet>(wk), wf = ploadu<Packet>(wk + kLanes);
    const Packet wg = ploadu<Packet>(wk + 2 * kLanes), wo = ploadu<Packet>(wk + 3 * kLanes);
    for (int r = 0; r < kRows; ++r) {
      const Packet hk = pset1<Packet>(h_prev[static_cast<std::size_t>(row + r) * padded_units + k]);
      acc[0][r] = pmadd(wi, hk, acc[0][r]);
      acc[1][r] = pmadd(wf, hk, acc[1][r]);
      acc[2][r] = pmadd(wg, hk, acc[2][r]);
      acc[3][r] = pmadd(wo, hk, acc[3][r]);
    }
  }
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
                       int in, int units)
    : in_(in),
      units_(units),
      groups_((units + kLanes - 1) / kLanes),
      padded_(4 * groups_ * kLanes) {
  // Packed row (group * 4 + gate) * lanes + lane holds LibTorch's row gate * u + unit.
  w_ih_.setZero(padded_, in);
  bias_.assign(padded_, 0.f);
  w_hh_.assign(static_cast<std::size_t>(groups_) * units * 4 * kLanes, 0.f);
  for (int gate = 0; gate < 4; ++gate) {
    for (int unit = 0; unit < units; ++unit) {
      const int group = unit / kLanes, lane = unit % kLanes, source = gate * units + unit;
      const int packed = (group * 4 + gate) * kLanes + lane;
      for (int c = 0; c < in; ++c) w_ih_(packed, c) = w_ih[source * in + c];
      bias_[packed] = b_ih[source] + b_hh[source];
      for (int k = 0; k < units; ++k) {
        w_hh_[((static_cast<std::size_t>(group) * units + k) * 4 + gate) * kLanes + lane] =
            w_hh[source * units + k];
      }
    }
  }
}

void PackedLstm::run(const float* x, int rows, int steps, float* final_h, float* sequence) const {
  const Eigen::Index columns = static_cast<Eigen::Index>(rows) * steps;
  MatrixMap pre = scratchMatrix(Buffer::kInputProjection, padded_, columns);
  pre.noalias() = w_ih_ * Eigen::Map<const Eigen::MatrixXf>(x, in_, columns);
  pre.colwise() += Eigen::Map<const Eigen::VectorXf>(bias_.data(), padded_);
  // Padded units have zero weights and bias: their c and h stay 0 and are never read.
  const int padded_units = groups_ * kLanes;
  std::vector<float> h0(static_cast<std::size_t>(padded_units) * rows, 0.f), h1(h0), c(h0);
  float* h_prev = h0.data();
  float* h_next = h1.data();
  const std::size_t pre_stride = static_cast<std::size_t>(steps) * padded_;
  for (int t = 0; t < steps; ++t) {
    for (int group = 0; group < groups_; ++group) {
      const float* w = w_hh_.data() + static_cast<std::size_t>(group) * units_ * 4 * kLanes;
      const float* pre_t = pre.data() + static_cast<std::size_t>(t) * padded_ + group * 4 * kLanes;
      int row = 0;
      for (; row + kTileRows <= rows; row += kTileRows) {
        cellTile<kTileRows>(w, pre_t, pre_stride, h_prev, h_next, c.data(), units_, padded_units,
                            group, row);
      }
      for (; row < rows; ++row) {
        cellTile<1>(w, pre_t, pre_stride, h_prev, h_next, c.data(), units_, padded_units, group,
                    row);
      }
    }
    if (sequence) {
      for (int r = 0; r < rows; ++r) {
        std::copy(h_next + static_cast<std::size_t>(r) * padded_units,
                  h_next + static_cast<std::size_t>(r) * padded_units + units_,
                  sequence + (static_cast<std::size_t>(r) * steps + t) * units_);
      }
    }
    std::swap(h_prev, h_next);
  }
  for (int r = 0; final_h && r < rows; ++r) {
    std::copy(h_prev + static_cast<std::size_t>(r) * padded_units,
              h_prev + static_cast<std::size_t>(r) * padded_units + units_,
              final_h + static_cast<std::size_t>(r) * units_);
  }
}

}  // namespace regolith::classifier::native
