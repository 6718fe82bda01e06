#include "rkhs/search/mlp.hpp"

#include <string>

#include "rkhs/base/error.hpp"

namespace rkhs::search {

std::vector<int> Mlp::Sizes(int in, int width, int layers, int out) {
  std::vector<int> sizes{in};
  for (int l = 0; l < layers; ++l) sizes.push_back(width);
  sizes.push_back(out);
  return sizes;
}

Mlp::Mlp(std::vector<int> sizes) : sizes_(std::move(sizes)) {
  if (sizes_.size() < 2) throw Error("mlp sizes: need at least {inputs, outputs}");
  for (std::size_t l = 0; l < sizes_.size(); ++l)
    if (sizes_[l] < 1)
      throw Error(FieldValue("mlp sizes[" + std::to_string(l) + "]", sizes_[l]) +
                  ": must be >= 1");
  Eigen::Index total = 0;
  for (std::size_t l = 0; l + 1 < sizes_.size(); ++l) {
    offsets_.push_back(total);
    total += static_cast<Eigen::Index>(sizes_[l + 1]) * (sizes_[l] + 1);
  }
  params_ = Eigen::VectorXd::Zero(total);
}

void Mlp::Initialize(double hidden_gain, double output_gain, std::mt19937_64& rng) {
  std::normal_distribution<double> normal(0.0, 1.0);
  const int layers = static_cast<int>(sizes_.size()) - 1;
  for (int l = 0; l < layers; ++l) {
    const int rows = sizes_[l + 1], cols = sizes_[l];
    // torch: a (rows x cols) normal matrix, transposed when rows < cols so that QR is of a tall
    // matrix; Q's columns are orthonormal; signs by diag(R).
    const bool transpose = rows < cols;
    const int tall = transpose ? cols : rows, wide = transpose ? rows : cols;
    Eigen::MatrixXd flat(rows, cols);
    for (int i = 0; i < rows; ++i)
      for (int j = 0; j < cols; ++j) flat(i, j) = normal(rng);
    Eigen::MatrixXd M = transpose ? Eigen::MatrixXd(flat.transpose()) : flat;
    Eigen::HouseholderQR<Eigen::MatrixXd> qr(M);
    Eigen::MatrixXd Q = qr.householderQ() * Eigen::MatrixXd::Identity(tall, wide);
    const Eigen::MatrixXd R = qr.matrixQR().topRows(wide).triangularView<Eigen::Upper>();
    for (int j = 0; j < wide; ++j)
      if (R(j, j) < 0.0) Q.col(j) = -Q.col(j);
    const double gain = l + 1 == layers ? output_gain : hidden_gain;
    Eigen::Map<Eigen::MatrixXd> W(params_.data() + WeightOffset(l), rows, cols);
    W = gain * (transpose ? Eigen::MatrixXd(Q.transpose()) : Q);
    params_.segment(BiasOffset(l), rows).setZero();
  }
}

void Mlp::set_params(const Eigen::VectorXd& p) {
  if (p.size() != params_.size())
    throw Error(FieldValue("mlp params size", p.size()) + ": the network has " +
                std::to_string(params_.size()) + " parameters");
  params_ = p;
}

void Mlp::Forward(const Eigen::Ref<const Eigen::MatrixXd>& X, Cache& cache,
                  Eigen::MatrixXd& out) const {
  if (X.rows() != input_dim())
    throw Error(FieldValue("mlp input rows", X.rows()) + ": the network takes " +
                std::to_string(input_dim()) + " inputs");
  const int layers = static_cast<int>(sizes_.size()) - 1;
  cache.inputs.resize(layers);
  cache.inputs[0] = X;
  for (int l = 0; l < layers; ++l) {
    const Eigen::Map<const Eigen::MatrixXd> W(params_.data() + WeightOffset(l), sizes_[l + 1],
                                              sizes_[l]);
    const Eigen::Map<const Eigen::VectorXd> b(params_.data() + BiasOffset(l), sizes_[l + 1]);
    Eigen::MatrixXd& target = l + 1 == layers ? out : cache.inputs[l + 1];
    target.noalias() = W * cache.inputs[l];
    target.colwise() += b;
    if (l + 1 < layers) target = target.array().tanh();
  }
}

Eigen::MatrixXd Mlp::Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& X) const {
  Cache cache;
  Eigen::MatrixXd out;
  Forward(X, cache, out);
  return out;
}

void Mlp::EvaluateOne(const Eigen::Ref<const Eigen::VectorXd>& x,
                      Eigen::Ref<Eigen::VectorXd> out) const {
  constexpr int kMaxWidth = 256;
  if (x.size() != input_dim() || out.size() != output_dim())
    throw Error("mlp EvaluateOne: input " + std::to_string(x.size()) + " / output " +
                std::to_string(out.size()) + ", the network is " + std::to_string(input_dim()) +
                " -> " + std::to_string(output_dim()));
  Eigen::Matrix<double, Eigen::Dynamic, 1, 0, kMaxWidth, 1> a, z;
  const int layers = static_cast<int>(sizes_.size()) - 1;
  bool small = true;
  for (int s : sizes_) small = small && s <= kMaxWidth;
  if (!small) {
    out = Evaluate(x).col(0);
    return;
  }
  a = x;
  for (int l = 0; l < layers; ++l) {
    const Eigen::Map<const Eigen::MatrixXd> W(params_.data() + WeightOffset(l), sizes_[l + 1],
                                              sizes_[l]);
    const Eigen::Map<const Eigen::VectorXd> b(params_.data() + BiasOffset(l), sizes_[l + 1]);
    z.noalias() = W * a;
    z += b;
    if (l + 1 < layers) {
      a = z.array().tanh();
    } else {
      out = z;
    }
  }
}

void Mlp::ForwardTangent(const Cache& cache, const Eigen::Ref<const Eigen::VectorXd>& dparams,
                         Eigen::MatrixXd& dout, Scratch* scratch) const {
  const int layers = static_cast<int>(sizes_.size()) - 1;
  if (static_cast<int>(cache.inputs.size()) != layers || dparams.size() != params_.size())
    throw Error("mlp ForwardTangent: cache or parameter direction of the wrong shape");
  // dz_l = dW_l h_l + W_l dh_l + db_l, dh_{l+1} = (1 - h_{l+1}^2) dz_l, dh_0 = 0 (the inputs).
  Scratch local;
  Scratch& buffers = scratch ? *scratch : local;
  Eigen::MatrixXd &dh = buffers.a, &dz = buffers.b;
  for (int l = 0; l < layers; ++l) {
    const Eigen::Map<const Eigen::MatrixXd> W(params_.data() + WeightOffset(l), sizes_[l + 1],
                                              sizes_[l]);
    const Eigen::Map<const Eigen::MatrixXd> dW(dparams.data() + WeightOffset(l), sizes_[l + 1],
                                               sizes_[l]);
    Eigen::MatrixXd& target = l + 1 == layers ? dout : dz;
    target.noalias() = dW * cache.inputs[l];
    if (l > 0) target.noalias() += W * dh;
    target.colwise() += dparams.segment(BiasOffset(l), sizes_[l + 1]);
    if (l + 1 < layers) dh = dz.array() * (1.0 - cache.inputs[l + 1].array().square());
  }
}

void Mlp::Backward(const Cache& cache, const Eigen::Ref<const Eigen::MatrixXd>& dout,
                   Eigen::Ref<Eigen::VectorXd> grad, Scratch* scratch) const {
  const int layers = static_cast<int>(sizes_.size()) - 1;
  if (static_cast<int>(cache.inputs.size()) != layers || grad.size() != params_.size() ||
      dout.rows() != output_dim() || dout.cols() != cache.inputs[0].cols())
    throw Error("mlp Backward: cache, gradient or output gradient of the wrong shape");
  Scratch local;
  Scratch& buffers = scratch ? *scratch : local;
  Eigen::MatrixXd &dz = buffers.a, &dh = buffers.b;  // hidden width x batch, reused
  for (int l = layers - 1; l >= 0; --l) {
    // The output layer reads dout itself; the hidden ones dz.
    const auto layer = [&](const auto& g) {
      Eigen::Map<Eigen::MatrixXd> dW(grad.data() + WeightOffset(l), sizes_[l + 1], sizes_[l]);
      dW.noalias() += g * cache.inputs[l].transpose();
      grad.segment(BiasOffset(l), sizes_[l + 1]) += g.rowwise().sum();
      if (l == 0) return;
      const Eigen::Map<const Eigen::MatrixXd> W(params_.data() + WeightOffset(l), sizes_[l + 1],
                                                sizes_[l]);
      dh.noalias() = W.transpose() * g;
    };
    if (l == layers - 1) {
      layer(dout);
    } else {
      layer(dz);
    }
    if (l == 0) break;
    // tanh' = 1 - tanh^2, with tanh the layer's input (the previous layer's output).
    dz = dh.array() * (1.0 - cache.inputs[l].array().square());
  }
}

}  // namespace rkhs::search
