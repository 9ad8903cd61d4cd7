"""Warps from the unit square to sampling domains, each with its density.

All inputs ``u`` are (n, 2) float64 in [0, 1)^2. Densities are per unit area (disk, triangle) or
per unit solid angle (sphere, hemisphere). Each warp has a chi-square test in
``tests/test_warps.py``.
"""

from __future__ import annotations

import numpy as np

INV_PI = 1.0 / np.pi
INV_FOUR_PI = 0.25 / np.pi


def square_to_uniform_disk_concentric(u: np.ndarray) -> np.ndarray:
    """Shirley-Chiu concentric map to the unit disk -> (n, 2); density 1/pi."""
    a = 2.0 * u[:, 0] - 1.0
    b = 2.0 * u[:, 1] - 1.0
    use_a = np.abs(a) > np.abs(b)
    safe_a = np.where(a == 0.0, 1.0, a)
    safe_b = np.where(b == 0.0, 1.0, b)
    r = np.where(use_a, a, b)
    phi = np.where(use_a, (np.pi / 4.0) * (b / safe_a), (np.pi / 2.0) - (np.pi / 4.0) * (a / safe_b))
    zero = (a == 0.0) & (b == 0.0)
    r = np.where(zero, 0.0, r)
    return np.stack([r * np.cos(phi), r * np.sin(phi)], axis=-1)


def square_to_uniform_disk_concentric_pdf(p: np.ndarray) -> np.ndarray:
    """Density of :func:`square_to_uniform_disk_concentric` at points p (n, 2)."""
    return np.where(np.sum(p * p, axis=-1) <= 1.0, INV_PI, 0.0)


def square_to_cosine_hemisphere(u: np.ndarray) -> np.ndarray:
    """Cosine-weighted directions about +z (Malley's method) -> (n, 3); density cos(theta)/pi."""
    d = square_to_uniform_disk_concentric(u)
    z = np.sqrt(np.maximum(0.0, 1.0 - np.sum(d * d, axis=-1)))
    return np.concatenate([d, z[:, None]], axis=-1)


def square_to_cosine_hemisphere_pdf(v: np.ndarray) -> np.ndarray:
    """Density of :func:`square_to_cosine_hemisphere` at unit directions v (n, 3)."""
    return np.maximum(v[:, 2], 0.0) * INV_PI


def square_to_uniform_sphere(u: np.ndarray) -> np.ndarray:
    """Uniform directions on the unit sphere -> (n, 3); density 1/(4 pi)."""
    z = 1.0 - 2.0 * u[:, 1]
    r = np.sqrt(np.maximum(0.0, 1.0 - z * z))
    phi = 2.0 * np.pi * u[:, 0]
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


def square_to_uniform_sphere_pdf(v: np.ndarray) -> np.ndarray:
    """Density of :func:`square_to_uniform_sphere`."""
    return np.full(v.shape[0], INV_FOUR_PI)


def square_to_uniform_triangle(u: np.ndarray) -> np.ndarray:
    """Uniform barycentrics (b1, b2) on a triangle (square-root parametrisation) -> (n, 2).

    A point is ``(1 - b1 - b2) p0 + b1 p1 + b2 p2``; density 1 / area."""
    su = np.sqrt(u[:, 0])
    return np.stack([1.0 - su, u[:, 1] * su], axis=-1)
