"""Gymnasium-style spaces (Gymnasium is not a dependency): Discrete, Box, MultiDiscrete with the
attributes and methods Gymnasium 1.x's have (n / start / shape / low / high / dtype / np_random,
sample(mask=None, probability=None), contains(), seed()). seed(s) seeds sample()'s numpy
Generator and returns s; seed() (or a first sample() of a never-seeded space) draws the seed from
the OS's entropy and returns it, as Gymnasium does. A space may also be built with seed=<a
numpy Generator>, which it then uses as it is."""
import numpy as np


def _check_seed(seed):
    """A seed is a non-negative Python or NumPy integer (not a bool)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)):
        raise TypeError(f"seed = {seed!r}: must be a non-negative integer or None")
    if int(seed) < 0:
        raise ValueError(f"seed = {seed}: must be a non-negative integer or None")
    return int(seed)


class Space:
    """Base of the spaces: shape, dtype and the random generator of sample()."""

    def __init__(self, shape, dtype, seed=None):
        self.shape = tuple(shape) if shape is not None else None
        self.dtype = np.dtype(dtype) if dtype is not None else None
        self._np_random = None
        if isinstance(seed, np.random.Generator):
            self._np_random = seed
        elif seed is not None:
            self.seed(seed)

    @property
    def np_random(self):
        """The Generator of sample() (seeded from the OS's entropy on first use if never seeded)."""
        if self._np_random is None:
            self.seed()
        return self._np_random

    def seed(self, seed=None):
        """Seeds sample()'s generator with `seed` (drawn from the OS's entropy when None) and
        returns the seed used, an int."""
        seed = np.random.SeedSequence().entropy if seed is None else _check_seed(seed)
        self._np_random = np.random.default_rng(seed)
        return int(seed)

    def __contains__(self, x):
        return self.contains(x)


def _check_mask(mask, n, name):
    """A binary mask: an np.int8 array of shape (n,) with values 0 or 1."""
    if not isinstance(mask, np.ndarray):
        raise TypeError(f"{name}: must be a numpy array of dtype int8, got {type(mask).__name__}")
    if mask.dtype != np.int8:
        raise TypeError(f"{name}: dtype must be int8, got {mask.dtype}")
    if mask.shape != (n,):
        raise ValueError(f"{name}: shape must be ({n},), got {mask.shape}")
    if not np.all((mask == 0) | (mask == 1)):
        raise ValueError(f"{name}: every value must be 0 or 1")


def _check_probability(probability, n, name):
    """A probability vector: an np.float64 array of shape (n,) in [0, 1] summing to 1."""
    if not isinstance(probability, np.ndarray):
        raise TypeError(f"{name}: must be a numpy array of dtype float64, got "
                        f"{type(probability).__name__}")
    if probability.dtype != np.float64:
        raise TypeError(f"{name}: dtype must be float64, got {probability.dtype}")
    if probability.shape != (n,):
        raise ValueError(f"{name}: shape must be ({n},), got {probability.shape}")
    if not np.all((probability >= 0) & (probability <= 1)):
        raise ValueError(f"{name}: every value must be in [0, 1]")
    if not np.isclose(probability.sum(), 1.0):
        raise ValueError(f"{name}: must sum to 1, sums to {probability.sum()}")


class Discrete(Space):
    """{start, ..., start + n - 1}."""

    def __init__(self, n, seed=None, start=0):
        if int(n) <= 0:
            raise ValueError(f"Discrete: n = {n}: must be >= 1")
        self.n = np.int64(n)
        self.start = np.int64(start)
        super().__init__((), np.int64, seed)

    def sample(self, mask=None, probability=None):
        """A uniform draw; with `mask` (int8, shape (n,), 1 = allowed) uniform over the allowed
        values (`start` when none is); with `probability` (float64, shape (n,), summing to 1)
        from that distribution. At most one of the two."""
        if mask is not None and probability is not None:
            raise ValueError("Discrete.sample: give mask or probability, not both")
        if mask is not None:
            _check_mask(mask, int(self.n), "Discrete.sample mask")
            allowed = np.flatnonzero(mask == 1)
            if allowed.size == 0:
                return np.int64(self.start)
            return np.int64(self.start + self.np_random.choice(allowed))
        if probability is not None:
            _check_probability(probability, int(self.n), "Discrete.sample probability")
            return np.int64(self.start + self.np_random.choice(int(self.n), p=probability))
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

    def sample(self, mask=None, probability=None):
        """Uniform on bounded coordinates, exponential / normal where a bound is infinite (as
        Gymnasium samples). A Box takes no mask or probability (Gymnasium's rule)."""
        if mask is not None or probability is not None:
            raise ValueError("Box.sample: a Box takes no mask or probability")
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

    def sample(self, mask=None, probability=None):
        """Independent draws per entry; `mask` / `probability`: a tuple with one Discrete-style
        mask / probability vector per entry (a 1-D nvec)."""
        if mask is not None and probability is not None:
            raise ValueError("MultiDiscrete.sample: give mask or probability, not both")
        per_entry = mask if mask is not None else probability
        if per_entry is None:
            return self.np_random.integers(self.nvec).astype(self.dtype)
        if self.nvec.ndim != 1 or not isinstance(per_entry, tuple) or len(per_entry) != self.nvec.size:
            raise ValueError(f"MultiDiscrete.sample: {'mask' if mask is not None else 'probability'} "
                             f"must be a tuple of {self.nvec.size} arrays (one per entry)")
        out = np.empty(self.nvec.shape, dtype=self.dtype)
        for i, n in enumerate(self.nvec):
            d = Discrete(int(n), seed=self.np_random)
            out[i] = d.sample(mask=per_entry[i]) if mask is not None else d.sample(probability=per_entry[i])
        return out

    def contains(self, x):
        # A bool is not an integer here (as Discrete's), also inside a list ([0, True] would
        # become an integer array): what VectorEnv.step refuses.
        if isinstance(x, (list, tuple)) and any(isinstance(e, (bool, np.bool_)) for e in x):
            return False
        x = np.asarray(x)
        return bool(x.shape == self.shape and np.issubdtype(x.dtype, np.integer)
                    and np.all(x >= 0) and np.all(x < self.nvec))

    def __repr__(self):
        return f"MultiDiscrete({self.nvec})"
