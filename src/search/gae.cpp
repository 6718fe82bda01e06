#include "rkhs/search/gae.hpp"

#include <string>

#include "rkhs/base/error.hpp"

namespace rkhs::search {

Advantages GeneralizedAdvantages(const Eigen::Ref<const Eigen::VectorXd>& rewards,
                                 const Eigen::Ref<const Eigen::VectorXd>& values,
                                 const Eigen::Ref<const Eigen::VectorXd>& next_values,
                                 const Eigen::Ref<const Eigen::VectorXd>& terminated,
                                 const Eigen::Ref<const Eigen::VectorXi>& truncated, double gamma,
                                 double lambda) {
  const Eigen::Index T = rewards.size();
  if (T < 1 || values.size() != T || next_values.size() != T || terminated.size() != T ||
      truncated.size() != T)
    throw Error("gae: rewards, values, next_values, terminated and truncated must have one "
                "length >= 1 (rewards has " + std::to_string(T) + ")");
  if (!(gamma >= 0.0 && gamma <= 1.0)) throw Error(FieldValue("gamma", gamma) + ": must be in [0, 1]");
  if (!(lambda >= 0.0 && lambda <= 1.0))
    throw Error(FieldValue("gae_lambda", lambda) + ": must be in [0, 1]");
  Advantages out;
  out.advantages.resize(T);
  double next = 0.0;  // A_{t+1}
  for (Eigen::Index t = T - 1; t >= 0; --t) {
    const bool term = terminated[t] != 0.0;
    const bool end = term || truncated[t] != 0;
    const double delta = rewards[t] + (term ? 0.0 : gamma * next_values[t]) - values[t];
    const double carry = (t + 1 < T && !end) ? gamma * lambda * next : 0.0;
    out.advantages[t] = delta + carry;
    next = out.advantages[t];
  }
  out.returns = out.advantages + values;
  return out;
}

}  // namespace rkhs::search
