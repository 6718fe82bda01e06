// rkhs/search/mlp.hpp — a small fully connected network (tanh hidden layers, linear output) with
// hand-written backpropagation in Eigen GEMMs: the policy and value networks of PPO-clip
// (docs/design.md §7). Batches are column-major, one sample per column (features x batch), so
// every layer is one GEMM W H + b.
//
// The parameters live in one flat vector (per layer: W, out x in column-major, then b), which is
// what the optimizer (search::Adam) and gradient checks see.
#pragma once

#include <Eigen/Dense>
#include <cstdint>
#include <random>
#include <vector>

namespace rkhs::search {

class Mlp {
 public:
  /// Activations of one forward pass, kept for Backward: inputs[l] is the input of layer l
  /// (inputs[0] the batch itself, inputs[l] = tanh(z_{l-1}) for l >= 1).
  struct Cache {
    std::vector<Eigen::MatrixXd> inputs;
  };

  /// Buffers ForwardTangent and Backward may reuse across calls (hidden width x batch each):
  /// with a batch of thousands they are megabytes, which fresh allocations page-fault in every
  /// call (TRPO's conjugate gradient calls both ten times per iteration).
  struct Scratch {
    Eigen::MatrixXd a, b;
  };

  Mlp() = default;
  /// sizes = {in, hidden..., out}, at least {in, out}, every size >= 1 (rkhs::Error otherwise).
  /// Parameters are zero until Initialize / set_params.
  explicit Mlp(std::vector<int> sizes);
  /// The sizes {in, width x layers, out} of `layers` hidden layers of one width.
  static std::vector<int> Sizes(int in, int width, int layers, int out);

  /// torch.nn.init.orthogonal_ weights (an orthonormal matrix from the QR of a standard normal
  /// one, signs fixed by R's diagonal) times `hidden_gain` for hidden layers and `output_gain`
  /// for the last; biases 0 (CleanRL's layer_init).
  void Initialize(double hidden_gain, double output_gain, std::mt19937_64& rng);

  const std::vector<int>& sizes() const { return sizes_; }
  int input_dim() const { return sizes_.front(); }
  int output_dim() const { return sizes_.back(); }
  Eigen::Index num_params() const { return params_.size(); }
  const Eigen::VectorXd& params() const { return params_; }
  Eigen::VectorXd& mutable_params() { return params_; }
  /// Throws rkhs::Error unless p has num_params() entries.
  void set_params(const Eigen::VectorXd& p);

  /// out = network(X), X input_dim x batch, out output_dim x batch; fills `cache`.
  void Forward(const Eigen::Ref<const Eigen::MatrixXd>& X, Cache& cache, Eigen::MatrixXd& out) const;
  /// Forward without a cache (evaluation, rollouts).
  Eigen::MatrixXd Evaluate(const Eigen::Ref<const Eigen::MatrixXd>& X) const;
  /// One sample: out = network(x), without heap allocation for networks up to 256 wide.
  void EvaluateOne(const Eigen::Ref<const Eigen::VectorXd>& x, Eigen::Ref<Eigen::VectorXd> out) const;
  /// Forward-mode derivative at the batch of `cache` (a Forward's): dout = J dparams, the
  /// directional derivative of the outputs (output_dim x batch) along `dparams` (num_params),
  /// one GEMM per layer (TRPO's Fisher-vector products: J v, then Backward of M J v).
  void ForwardTangent(const Cache& cache, const Eigen::Ref<const Eigen::VectorXd>& dparams,
                      Eigen::MatrixXd& dout, Scratch* scratch = nullptr) const;
  /// grad += d(sum_ij dout(i, j) out(i, j)) / d params, for the batch of `cache`.
  void Backward(const Cache& cache, const Eigen::Ref<const Eigen::MatrixXd>& dout,
                Eigen::Ref<Eigen::VectorXd> grad, Scratch* scratch = nullptr) const;

 private:
  // Views of layer l's weights and bias inside a flat vector.
  Eigen::Index WeightOffset(int l) const { return offsets_[l]; }
  Eigen::Index BiasOffset(int l) const {
    return offsets_[l] + static_cast<Eigen::Index>(sizes_[l + 1]) * sizes_[l];
  }

  std::vector<int> sizes_;
  std::vector<Eigen::Index> offsets_;
  Eigen::VectorXd params_;
};

}  // namespace rkhs::search
