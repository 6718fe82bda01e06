#include "rkhs/search/adam.hpp"

#include <cmath>

#include "rkhs/base/error.hpp"

namespace rkhs::search {

Adam::Adam(Eigen::Index size, Options options) : options_(options) {
  if (size < 1) throw Error(FieldValue("adam size", size) + ": must be >= 1");
  set_learning_rate(options.learning_rate);
  if (!(options.beta1 >= 0.0 && options.beta1 < 1.0))
    throw Error(FieldValue("beta1", options.beta1) + ": must be in [0, 1)");
  if (!(options.beta2 >= 0.0 && options.beta2 < 1.0))
    throw Error(FieldValue("beta2", options.beta2) + ": must be in [0, 1)");
  if (!(options.eps > 0.0 && std::isfinite(options.eps)))
    throw Error(FieldValue("eps", options.eps) + ": must be finite and > 0");
  m_ = Eigen::VectorXd::Zero(size);
  v_ = Eigen::VectorXd::Zero(size);
}

void Adam::set_learning_rate(double lr) {
  if (!(lr > 0.0 && std::isfinite(lr)))
    throw Error(FieldValue("learning_rate", lr) + ": must be finite and > 0");
  options_.learning_rate = lr;
}

void Adam::Step(Eigen::Ref<Eigen::VectorXd> params, const Eigen::Ref<const Eigen::VectorXd>& grad) {
  if (params.size() != m_.size() || grad.size() != m_.size())
    throw Error("adam: parameters / gradient of size " + std::to_string(params.size()) + " / " +
                std::to_string(grad.size()) + ", the optimizer has " + std::to_string(m_.size()));
  ++t_;
  const double b1 = options_.beta1, b2 = options_.beta2;
  m_ = b1 * m_ + (1.0 - b1) * grad;
  v_ = b2 * v_ + (1.0 - b2) * grad.cwiseAbs2();
  const double c1 = 1.0 - std::pow(b1, t_), c2 = 1.0 - std::pow(b2, t_);
  params.array() -=
      options_.learning_rate * (m_.array() / c1) / ((v_.array() / c2).sqrt() + options_.eps);
}

void Adam::Transfer(base::StateArchive& ar, const std::string& prefix) {
  const Eigen::Index size = m_.size();
  ar.Field(prefix + ".m", m_);
  ar.Field(prefix + ".v", v_);
  ar.Field(prefix + ".t", t_);
  ar.Field(prefix + ".learning_rate", options_.learning_rate);
  if (ar.loading() && (m_.size() != size || v_.size() != size))
    throw Error(ar.source() + ": " + prefix + " has " + std::to_string(m_.size()) +
                " moments, the network " + std::to_string(size) + " parameters");
}

}  // namespace rkhs::search
