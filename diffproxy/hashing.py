"""Counter-based hashing: random numbers keyed by (seed, tile index, salt), not by draw order.

Keying randomness by the tile index means changing a count adds or removes tiles without
reshuffling the random values of the tiles that remain.
"""

from __future__ import annotations

import numpy as np

_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_GOLDEN = np.uint64(0x9E3779B97F4A7C15)


def _mix(h: np.ndarray) -> np.ndarray:
    """SplitMix64 finaliser: a bijective avalanche on uint64."""
    h = (h ^ (h >> np.uint64(30))) * _M1
    h = (h ^ (h >> np.uint64(27))) * _M2
    return h ^ (h >> np.uint64(31))


def hash_u64(seed: int, *keys: np.ndarray | int) -> np.ndarray:
    """Hash integer keys (broadcast together) with a seed into uint64 values."""
    with np.errstate(over="ignore"):
        h = _mix(np.uint64(seed % (1 << 64)) + _GOLDEN)
        for k in keys:
            k = np.asarray(k).astype(np.int64).astype(np.uint64)
            h = _mix(h ^ (k + _GOLDEN + (h << np.uint64(6)) + (h >> np.uint64(2))))
    return np.asarray(h)


def hash_uniform(seed: int, *keys: np.ndarray | int) -> np.ndarray:
    """Uniform float64 in [0, 1) for each key tuple; identical keys give identical values."""
    return (hash_u64(seed, *keys) >> np.uint64(11)).astype(np.float64) * (1.0 / (1 << 53))


def random_factor(u: np.ndarray, amount: float) -> np.ndarray:
    """lerp(1, u, amount): DiffMat's way of turning a uniform u into a multiplicative randomness
    (1 when `amount` is 0, u itself when it is 1)."""
    return 1.0 - amount * (1.0 - u)
