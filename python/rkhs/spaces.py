"""Gymnasium-style spaces (Gymnasium is not a dependency): Discrete, Box, MultiDiscrete with the
attributes and methods Gymnasium's have (n / shape / low / high / dtype, sample(), contains(),
seed()). sample() draws from a numpy Generator seeded by seed() (default: seeded with None, i.e.
fresh entropy, as Gymnasium does)."""
import numpy as np


class Space:
    """Base of the spaces: shape, dtype and the random generator of sample()."""

    def __init__(self, shape, dtype, seed=None):
        self.shape = tuple(shape) if shape is not None else None
        self.dtype = np.dtype(dtype) if dtype is not None else None
        self._np_random = None
        if seed is not None:
            self.seed(seed)

    @property
    def np_random(self):
        if self._np_random is None:
            self.seed()
        return self._np_random

    def seed(self, seed=None):
        """Seeds sample()'s generator; returns [seed]."""
        self._np_random = np.random.default_rng(seed)
        return [seed]

    def __contains__(self, x):
        return self.contains(x)


class Discrete(Space):
    """{start, ..., start + n - 1}."""

    def __init__(self, n, seed=None, start=0):
        if int(n) <= 0:
            raise ValueError(f"Discrete: n = {n}: must be >= 1")
        self.n = np.int64(n)
        self.start = np.int64(start)
        super().__init__((), np.int64, seed)

    def sample(self):
        return np.int64(self.start + self.np_random.integers(self.n))

    def contains(self, x):
        if isinstance(x, (bool, np.bool_)):
            return False
        if isinstance(x, (int, np.integer)):
            v = int(x)
        elif isinstance(x, np.ndarray) and x.shape == () and np.issubdtype(x.dtype, np.integer):
            v = int(x)
        else:
            return False
        return int(self.start) <= v < int(self.start + self.n)

    def __repr__(self):
        return f"Discrete({int(self.n)})" if self.start == 0 else f"Discrete({int(self.n)}, start={int(self.start)})"

    def __eq__(self, other):
        return isinstance(other, Discrete) and self.n == other.n and self.start == other.start


class Box(Space):
    """The box [low, high] (bounds may be infinite) of arrays of `shape` and `dtype`."""

    def __init__(self, low, high, shape=None, dtype=np.float32, seed=None):
        dtype = np.dtype(dtype)
        if shape is None:
            shape = np.shape(low) if np.ndim(low) else np.shape(high)
        low = np.broadcast_to(np.asarray(low, dtype=np.float64), shape)
        high = np.broadcast_to(np.asarray(high, dtype=np.float64), shape)
        if np.any(low > high):
            raise ValueError("Box: low > high somewhere")
        super().__init__(shape, dtype, seed)
        self.low = low.astype(dtype)
        self.high = high.astype(dtype)

    def is_bounded(self, manner="both"):
        below = bool(np.all(np.isfinite(self.low)))
        above = bool(np.all(np.isfinite(self.high)))
        return {"both": below and above, "below": below, "above": above}[manner]

    def sample(self):
        """Uniform on bounded coordinates, exponential / normal where a bound is infinite (as
        Gymnasium samples)."""
        low = self.low.astype(np.float64)
        high = self.high.astype(np.float64)
        out = np.empty(self.shape)
        fin_lo, fin_hi = np.isfinite(low), np.isfinite(high)
        both = fin_lo & fin_hi
        out[both] = self.np_random.uniform(low[both], high[both])
        only_lo = fin_lo & ~fin_hi
        out[only_lo] = low[only_lo] + self.np_random.exponential(size=int(only_lo.sum()))
        only_hi = ~fin_lo & fin_hi
        out[only_hi] = high[only_hi] - self.np_random.exponential(size=int(only_hi.sum()))
        none = ~fin_lo & ~fin_hi
        out[none] = self.np_random.normal(size=int(none.sum()))
        return np.clip(out, low, high).astype(self.dtype)

    def contains(self, x):
        if not isinstance(x, np.ndarray):
            try:
                x = np.asarray(x, dtype=self.dtype)
            except (ValueError, TypeError):
                return False
        return bool(
            np.can_cast(x.dtype, self.dtype)
            and x.shape == self.shape
            and np.all(x >= self.low)
            and np.all(x <= self.high))

    def __repr__(self):
        return f"Box({self.low.min()}, {self.high.max()}, {self.shape}, {self.dtype})"

    def __eq__(self, other):
        return (isinstance(other, Box) and self.shape == other.shape and self.dtype == other.dtype
                and np.array_equal(self.low, other.low) and np.array_equal(self.high, other.high))


class MultiDiscrete(Space):
    """Integer vectors x with 0 <= x[i] < nvec[i] (a vector environment's actions)."""

    def __init__(self, nvec, dtype=np.int64, seed=None):
        self.nvec = np.asarray(nvec, dtype=np.int64)
        if np.any(self.nvec <= 0):
            raise ValueError("MultiDiscrete: every nvec entry must be >= 1")
        super().__init__(self.nvec.shape, dtype, seed)

    def sample(self):
        return self.np_random.integers(self.nvec).astype(self.dtype)

    def contains(self, x):
        x = np.asarray(x)
        return bool(x.shape == self.shape and np.issubdtype(x.dtype, np.integer)
                    and np.all(x >= 0) and np.all(x < self.nvec))

    def __repr__(self):
        return f"MultiDiscrete({self.nvec})"
