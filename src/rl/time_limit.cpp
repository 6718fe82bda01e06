#include "rkhs/rl/time_limit.hpp"

#include "rkhs/base/error.hpp"
#include "rkhs/base/state_archive.hpp"

namespace rkhs::rl {

// ---- TimeLimit ----------------------------------------------------------------------------------

void TimeLimit::TransferState(base::StateArchive& ar) {
  ar.Field("time_limit.elapsed", elapsed_);
  env_->TransferState(ar);
}

Eigen::VectorXd TimeLimit::ResetInRange(std::optional<std::uint64_t> seed, double low,
                                        double high) {
  Eigen::VectorXd obs = env_->ResetInRange(seed, low, high);
  elapsed_ = 0;
  return obs;
}

}  // namespace rkhs::rl
