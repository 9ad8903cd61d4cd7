"""Counter-based random numbers: a pure function of (seed, pixel, sample, dimension).

Nothing here has state. A *path key* is hashed once from ``(seed, pixel, sample)``; the
uniform variate of dimension ``d`` is ``hash(key, d)``. Replaying a path means re-evaluating the
same keys, so images do not depend on batch size, thread count or tile order (ARCHITECTURE
decision 9). Child streams (inner samples of a path tree, auxiliary paths) derive new keys with
:func:`child_key`.

The hash is the splitmix64 finaliser (Steele et al. 2014), applied to 64-bit counters.
"""

from __future__ import annotations

import numpy as np

_GOLDEN = np.uint64(0x9E3779B97F4A7C15)
_M1 = np.uint64(0xBF58476D1CE4E5B9)
_M2 = np.uint64(0x94D049BB133111EB)
_S30 = np.uint64(30)
_S27 = np.uint64(27)
_S31 = np.uint64(31)
_S11 = np.uint64(11)
_INV53 = 1.0 / float(1 << 53)

# Named dimensions. Camera dimensions come first; every bounce then owns a block of
# DIMS_PER_BOUNCE dimensions starting at DIM_BOUNCE0 + depth * DIMS_PER_BOUNCE.
DIM_FILM_X = 0
DIM_FILM_Y = 1
DIM_LENS_X = 2
DIM_LENS_Y = 3
DIM_BOUNCE0 = 4
DIMS_PER_BOUNCE = 8
OFF_LIGHT_SELECT = 0
OFF_LIGHT_U = 1  # and OFF_LIGHT_U + 1
OFF_BSDF_LOBE = 3
OFF_BSDF_U = 4  # and OFF_BSDF_U + 1
OFF_RR = 6


def mix64(x: np.ndarray) -> np.ndarray:
    """splitmix64 finaliser. ``x`` : uint64 array (not modified). Returns a new uint64 array."""
    with np.errstate(over="ignore"):
        z = x ^ (x >> _S30)
        z = z * _M1
        z ^= z >> _S27
        z *= _M2
        z ^= z >> _S31
    return z


def seed_mix(seed: int) -> np.uint64:
    """The hashed seed that :func:`path_keys` starts from."""
    return mix64(np.array([seed & 0xFFFFFFFFFFFFFFFF], dtype=np.uint64) + _GOLDEN)[0]


def path_keys(seed: int, pixel: np.ndarray, sample: np.ndarray) -> np.ndarray:
    """Keys of camera paths.

    Parameters
    ----------
    seed : int
    pixel : (n,) int, flat pixel index ``y * width + x``
    sample : (n,) int, sample index within the pixel

    Returns
    -------
    (n,) uint64
    """
    s = seed_mix(seed)
    p = np.asarray(pixel, dtype=np.uint64)
    k = np.asarray(sample, dtype=np.uint64)
    return mix64(mix64(s ^ (p * _GOLDEN)) + k)


def child_key(key: np.ndarray, child: int | np.ndarray, salt: int = 0) -> np.ndarray:
    """Key of child stream ``child`` (e.g. inner sample j) of the streams ``key``.

    ``salt`` separates families of children (inner samples vs auxiliary paths)."""
    with np.errstate(over="ignore"):
        c = np.asarray(child, dtype=np.uint64) + np.uint64(salt) * np.uint64(0x100000001B3)
        return mix64(key ^ mix64(c + _GOLDEN + np.uint64(1)))


def uniform(key: np.ndarray, dim: int | np.ndarray) -> np.ndarray:
    """Uniform variates in [0, 1) of dimension ``dim`` for each key.

    key : (n,) uint64 ; dim : int or (n,) int. Returns (n,) float64 with 53 random bits."""
    d = np.asarray(dim, dtype=np.uint64)
    with np.errstate(over="ignore"):
        off = (d + np.uint64(1)) * _GOLDEN
    h = mix64(key + off)
    return (h >> _S11).astype(np.float64) * _INV53


def uniform2(key: np.ndarray, dim: int) -> np.ndarray:
    """Two consecutive dimensions ``dim, dim + 1`` as an (n, 2) float64 array."""
    return np.stack([uniform(key, dim), uniform(key, dim + 1)], axis=-1)


def bounce_dim(depth: int | np.ndarray, offset: int) -> int | np.ndarray:
    """Dimension index of ``offset`` within the block of bounce ``depth``."""
    return DIM_BOUNCE0 + depth * DIMS_PER_BOUNCE + offset
