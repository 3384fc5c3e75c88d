// An LSTM layer's forward pass and backpropagation through time (TrainingLayers.h).
// Natively compiled (classifier/CMakeLists.txt).
#include "TrainingLayers.h"

namespace regolith::classifier::native {

namespace {
using Array = Eigen::ArrayXXf;
// sigma(x) = (1 + tanh(x / 2)) / 2: Eigen's vectorised tanh, no exp.
template <typename Block>
void sigmoidInPlace(Block&& b) {
  b = 0.5f * (0.5f * b).tanh() + 0.5f;
}
}  // namespace

LstmTrainer::LstmTrainer(int in, int units, Parameter* w_ih, Parameter* w_hh, Parameter* b_ih,
                         Parameter* b_hh)
    : in_(in), units_(units), w_ih_(w_ih), w_hh_(w_hh), b_ih_(b_ih), b_hh_(b_hh) {}

const float* LstmTrainer::forward(const float* x, int windows, int steps) {
  x_ = x, windows_ = windows, steps_ = steps;
  const int u = units_, columns = windows * steps;
  const Eigen::Map<const Eigen::MatrixXf> input(x, in_, columns);
  const Eigen::Map<const RowMatrix> w_ih(w_ih_->value, 4 * u, in_), w_hh(w_hh_->value, 4 * u, u);
  const Eigen::Map<const Eigen::VectorXf> b_ih(b_ih_->value, 4 * u), b_hh(b_hh_->value, 4 * u);
  gates_.resize(4 * u, columns);
  gates_.noalias() = w_ih * input;  // every step's input projection at once
  gates_.colwise() += b_ih + b_hh;
  cells_.resize(u, columns);
  hidden_.resize(u, columns);
  for (int t = 0; t < steps; ++t) {
    auto g = gates_.middleCols(t * windows, windows);
    if (t > 0) g.noalias() += w_hh * hidden_.middleCols((t - 1) * windows, windows);
    sigmoidInPlace(g.topRows(2 * u).array());
    g.middleRows(2 * u, u).array() = g.middleRows(2 * u, u).array().tanh();
    sigmoidInPlace(g.bottomRows(u).array());
    auto c = cells_.middleCols(t * windows, windows).array();
    c = g.topRows(u).array() * g.middleRows(2 * u, u).array();
    if (t > 0)
      c += g.middleRows(u, u).array() * cells_.middleCols((t - 1) * windows, windows).array();
    hidden_.middleCols(t * windows, windows).array() = g.bottomRows(u).array() * c.tanh();
  }
  return hidden_.data();
}

void LstmTrainer::backward(const float* d_h, float* d_x) {
  const int u = units_, n = windows_, columns = n * steps_;
  const Eigen::Map<const RowMatrix> w_ih(w_ih_->value, 4 * u, in_), w_hh(w_hh_->value, 4 * u, u);
  grad_gates_.resize(4 * u, columns);
  Eigen::MatrixXf dh_next = Eigen::MatrixXf::Zero(u, n);
  Array dc_next = Array::Zero(u, n);
  for (int t = steps_ - 1; t >= 0; --t) {
    const auto g = gates_.middleCols(t * n, n).array();
    const auto i = g.topRows(u), f = g.middleRows(u, u), cand = g.middleRows(2 * u, u),
               o = g.bottomRows(u);
    const Array tanh_c = cells_.middleCols(t * n, n).array().tanh();
    const Array dh =
        Eigen::Map<const Eigen::MatrixXf>(d_h + static_cast<std::size_t>(t) * n * u, u, n).array() +
        dh_next.array();
    const Array dc = dc_next + dh * o * (1 - tanh_c.square());
    auto dg = grad_gates_.middleCols(t * n, n).array();
    dg.topRows(u) = dc * cand * i * (1 - i);
    if (t > 0) {
      dg.middleRows(u, u) = dc * cells_.middleCols((t - 1) * n, n).array() * f * (1 - f);
    } else {
      dg.middleRows(u, u).setZero();  // c_{-1} = 0
    }
    dg.middleRows(2 * u, u) = dc * i * (1 - cand.square());
    dg.bottomRows(u) = dh * tanh_c * o * (1 - o);
    dc_next = dc * f;
    dh_next.noalias() = w_hh.transpose() * grad_gates_.middleCols(t * n, n);
  }
  const Eigen::Map<const Eigen::MatrixXf> input(x_, in_, columns);
  Eigen::Map<RowMatrix>(w_ih_->gradient.data(), 4 * u, in_).noalias() =
      grad_gates_ * input.transpose();
  auto d_w_hh = Eigen::Map<RowMatrix>(w_hh_->gradient.data(), 4 * u, u);
  if (steps_ > 1) {
    d_w_hh.noalias() =
        grad_gates_.rightCols(columns - n) * hidden_.leftCols(columns - n).transpose();
  } else {
    d_w_hh.setZero();
  }
  const Eigen::VectorXf d_bias = grad_gates_.rowwise().sum();
  Eigen::Map<Eigen::VectorXf>(b_ih_->gradient.data(), 4 * u) = d_bias;
  Eigen::Map<Eigen::VectorXf>(b_hh_->gradient.data(), 4 * u) = d_bias;
  if (d_x)
    Eigen::Map<Eigen::MatrixXf>(d_x, in_, columns).noalias() = w_ih.transpose() * grad_gates_;
}

}  // namespace regolith::classifier::native
