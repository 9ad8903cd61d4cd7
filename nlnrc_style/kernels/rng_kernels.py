"""splitmix64 counter-based random numbers, scalar and batch (bit-identical to :mod:`..rng`)."""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT

GOLDEN = np.uint64(0x9E3779B97F4A7C15)
M1 = np.uint64(0xBF58476D1CE4E5B9)
M2 = np.uint64(0x94D049BB133111EB)
INV53 = 1.0 / float(1 << 53)


@nb.njit(**JIT)
def mix64(x):
    z = x ^ (x >> np.uint64(30))
    z = z * M1
    z = z ^ (z >> np.uint64(27))
    z = z * M2
    return z ^ (z >> np.uint64(31))


@nb.njit(**JIT)
def uniform(key, dim):
    """Uniform in [0, 1) of dimension ``dim`` (int) for uint64 ``key``."""
    h = mix64(key + (np.uint64(dim) + np.uint64(1)) * GOLDEN)
    return np.float64(h >> np.uint64(11)) * INV53


@nb.njit(parallel=True, **JIT)
def uniform_batch(keys, dim):
    out = np.empty(keys.shape[0])
    for i in nb.prange(keys.shape[0]):
        out[i] = uniform(keys[i], dim)
    return out


@nb.njit(parallel=True, **JIT)
def uniform_matrix(keys, n):
    """(m, n) uniforms: row i holds dimensions 0..n-1 of key i (the values of rng.uniform)."""
    m = keys.shape[0]
    out = np.empty((m, n))
    for i in nb.prange(m):
        for j in range(n):
            out[i, j] = uniform(keys[i], j)
    return out
