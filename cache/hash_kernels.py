"""Compiled (numba) encodings: the multiresolution hash grid (forward and backward) and OneBlob.

Same lattice, hash and trilinear weights as :meth:`cache.encodings.HashGrid.forward_torch`
(Mueller et al. 2022): level l has resolution res[l]; the first ``n_dense`` levels index the
(res + 1)^3 lattice densely, the others by ``(x * 1) ^ (y * 2654435761) ^ (z * 805459861) mod T``
(T a power of two, so the modulo is a mask; coordinates are non-negative).
Positions and weights are computed in float32 like the torch path.

The forward pass loops over points (parallel); the backward pass loops over levels (parallel),
so every thread scatters into its own level's table and no two threads write the same entry.
"""

from __future__ import annotations

import numba as nb
import numpy as np

_JIT = dict(cache=True, nogil=True, fastmath=False, error_model="numpy")
P1 = np.int64(2654435761)
P2 = np.int64(805459861)


@nb.njit(inline="always", **_JIT)
def _corner(xi, yi, zi, r1, dense, mask):
    if dense:
        return (zi * r1 + yi) * r1 + xi
    return (xi ^ (yi * P1) ^ (zi * P2)) & mask


@nb.njit(inline="always", **_JIT)
def _cell(x, i, res_l):
    """Lattice cell and fractions of point i at resolution res_l (float32 like torch)."""
    px = np.float32(x[i, 0]) * res_l
    py = np.float32(x[i, 1]) * res_l
    pz = np.float32(x[i, 2]) * res_l
    bx, by, bz = np.floor(px), np.floor(py), np.floor(pz)
    return (np.int64(bx), np.int64(by), np.int64(bz),
            np.float32(px - bx), np.float32(py - by), np.float32(pz - bz))


@nb.njit(inline="always", **_JIT)
def _corner_weight(c, bx, by, bz, fx, fy, fz, r1, dense, mask):
    """Table row and trilinear weight of corner c (bit k = upper neighbour along axis k)."""
    one = np.float32(1.0)
    ox, oy, oz = c & 1, (c >> 1) & 1, (c >> 2) & 1
    w = ((fx if ox else one - fx) * (fy if oy else one - fy)) * (fz if oz else one - fz)
    return _corner(bx + ox, by + oy, bz + oz, r1, dense, mask), w


@nb.njit(parallel=True, **_JIT)
def hash_forward(x, tables, res, n_dense):
    """x (n, 3) float32 in [0, 1], tables (L, T, F) float32 -> features (n, L * F) float32."""
    n = x.shape[0]
    L, T, F = tables.shape
    out = np.zeros((n, L * F), np.float32)
    mask = np.int64(T - 1)
    for i in nb.prange(n):
        for lvl in range(L):
            res_l = np.float32(res[lvl])
            r1 = np.int64(res[lvl]) + 1
            dense = lvl < n_dense
            bx, by, bz, fx, fy, fz = _cell(x, i, res_l)
            for c in range(8):
                h, w = _corner_weight(c, bx, by, bz, fx, fy, fz, r1, dense, mask)
                for f in range(F):
                    out[i, lvl * F + f] += w * tables[lvl, h, f]
    return out


@nb.njit(parallel=True, **_JIT)
def hash_backward(x, grad_out, res, n_dense, T):
    """Gradient of sum(grad_out * features) with respect to the tables: (L, T, F) float32."""
    n = x.shape[0]
    L = res.shape[0]
    F = grad_out.shape[1] // L
    grad = np.zeros((L, T, F), np.float32)
    mask = np.int64(T - 1)
    for lvl in nb.prange(L):
        res_l = np.float32(res[lvl])
        r1 = np.int64(res[lvl]) + 1
        dense = lvl < n_dense
        for i in range(n):
            bx, by, bz, fx, fy, fz = _cell(x, i, res_l)
            for c in range(8):
                h, w = _corner_weight(c, bx, by, bz, fx, fy, fz, r1, dense, mask)
                for f in range(F):
                    grad[lvl, h, f] += w * grad_out[i, lvl * F + f]
    return grad


@nb.njit(inline="always", **_JIT)
def _biweight_cdf(z):
    one = np.float32(1.0)
    z = min(max(z, -one), one)
    z3 = z * z * z
    return np.float32(0.5) + np.float32(15.0 / 16.0) * (z - np.float32(2.0) * z3 / np.float32(3.0)
                                                        + z3 * z * z / np.float32(5.0))


@nb.njit(parallel=True, **_JIT)
def one_blob(x, n_bins):
    """OneBlob of x (n, d) float32: the mass of a biweight kernel of radius 1 / n_bins centred at
    x in each of n_bins bins of [0, 1], (n, d * n_bins) float32 (same maths as the torch module)."""
    n, d = x.shape
    out = np.empty((n, d * n_bins), np.float32)
    inv_s = np.float32(n_bins)
    nb_f = np.float32(n_bins)
    for i in nb.prange(n):
        for j in range(d):
            xi = x[i, j]
            for b in range(n_bins):
                lo = np.float32(b) / nb_f
                hi = np.float32(b + 1) / nb_f
                out[i, j * n_bins + b] = _biweight_cdf((hi - xi) * inv_s) - _biweight_cdf((lo - xi) * inv_s)
    return out
