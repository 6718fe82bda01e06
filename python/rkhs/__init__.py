"""rkhs-rl from Python: kernel methods for reinforcement learning, implemented in C++20.

NumPy arrays in and out; options are the keys of the C++ options schemas (the same keys as the
TOML configs and the ``rkhs`` program's flags; ``rkhs.option_fields(group)`` lists them with
their descriptions); errors raise :class:`rkhs.Error` (a ``ValueError``) carrying the C++
message, which names the offending field and value.

Main entry points:

* kernels and Gram matrices: :class:`Kernel` (``Kernel("gaussian", bandwidth=0.5).gram(X)``)
* policy evaluation: :func:`fit_q`, :class:`FixedPointKrr`, :class:`Transitions`
* environments with Gymnasium's API: :func:`make`, :func:`make_vec`, :mod:`rkhs.env_checker`
* RKHS-PPO: :class:`RkhsPpo` (``RkhsPpo(schedule={"power": 0.5}).train(make("cartpole"))``)
* tabular inverse RL: :class:`TabularMdp`, :func:`evaluate_dual`, :func:`run_reward_updates`
* the experiment runner: :func:`sweep`, :func:`run`
"""
from . import _rkhs
from ._rkhs import *  # noqa: F401,F403  (the extension's public names)
from ._rkhs import Error, __version__  # __version__: project()'s version in CMakeLists.txt
from . import spaces
from .spaces import Box, Discrete, MultiDiscrete
from .spec import EnvSpec
from .env_checker import check_env

__all__ = [name for name in dir(_rkhs) if not name.startswith("_")] + [
    "spaces", "Box", "Discrete", "MultiDiscrete", "EnvSpec", "check_env", "Error"]
