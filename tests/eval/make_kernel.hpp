// make_kernel.hpp — the state-action kernel of the eval tests (fixed_point_krr_test.cpp,
// nystrom_preconditioner_test.cpp; one executable, eval_tests).
#pragma once

#include "rkhs/kernels/kernels.hpp"
#include "rkhs/kernels/state_action_kernel.hpp"

namespace rkhs::eval {

/// The kernel of `type` with `bandwidth` (other parameters at their defaults) on `num_actions`
/// actions.
inline kernels::StateActionKernel MakeKernel(kernels::KernelType type, double bandwidth,
                                             int num_actions = 2) {
  kernels::KernelParams params;
  params.type = type;
  params.bandwidth = bandwidth;
  return kernels::StateActionKernel(kernels::Kernel(params), num_actions);
}

}  // namespace rkhs::eval
