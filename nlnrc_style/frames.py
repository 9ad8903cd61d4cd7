"""Orthonormal shading frames and small vector helpers (float64, arrays of shape (n, 3))."""

from __future__ import annotations

import numpy as np


def dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise dot product of (n, 3) arrays -> (n,)."""
    return np.einsum("ij,ij->i", a, b)


def norm(a: np.ndarray) -> np.ndarray:
    """Row-wise Euclidean length of (n, 3) -> (n,)."""
    return np.sqrt(dot(a, a))


def normalize(a: np.ndarray) -> np.ndarray:
    """Row-wise normalisation; zero rows stay zero instead of becoming NaN."""
    n = norm(a)
    return a / np.where(n > 0.0, n, 1.0)[:, None]


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of (n, 3) arrays."""
    return np.cross(a, b)


def coordinate_system(n: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Tangents ``(s, t)`` with ``(s, t, n)`` right-handed orthonormal.

    Branchless construction of Duff et al. 2017 ("Building an orthonormal basis, revisited").
    n : (n, 3) unit vectors. Returns two (n, 3) arrays.
    """
    x, y, z = n[:, 0], n[:, 1], n[:, 2]
    sign = np.where(z >= 0.0, 1.0, -1.0)
    a = -1.0 / (sign + z)
    b = x * y * a
    s = np.stack([1.0 + sign * x * x * a, sign * b, -sign * x], axis=-1)
    t = np.stack([b, sign + y * y * a, -y], axis=-1)
    return s, t


class Frame:
    """Shading frame of a batch of vertices: local z is the shading normal.

    Attributes ``s, t, n`` are (n, 3) float64.
    """

    __slots__ = ("s", "t", "n")

    def __init__(self, n: np.ndarray, dpdu: np.ndarray | None = None, use: np.ndarray | None = None):
        """n : (n, 3) unit normals. Rows where ``use`` (n,) bool is true take s = dp/du (``dpdu``,
        (n, 3)) made orthogonal to n and t = n x s (degenerate rows keep the default basis)."""
        self.n = n
        self.s, self.t = coordinate_system(n)
        if dpdu is not None and use is not None and np.any(use):
            u = dpdu[use]
            nn = n[use]
            sv = u - dot(u, nn)[:, None] * nn
            ls, lu = norm(sv), norm(u)
            ok = (ls > 1e-6 * lu) & (ls > 0.0)
            rows = np.flatnonzero(use)[ok]
            s_ok = sv[ok] / ls[ok][:, None]
            self.s[rows] = s_ok
            self.t[rows] = np.cross(nn[ok], s_ok)

    def to_local(self, v: np.ndarray) -> np.ndarray:
        """World (n, 3) -> local (n, 3)."""
        return np.stack([dot(v, self.s), dot(v, self.t), dot(v, self.n)], axis=-1)

    def to_world(self, v: np.ndarray) -> np.ndarray:
        """Local (n, 3) -> world (n, 3)."""
        return v[:, 0:1] * self.s + v[:, 1:2] * self.t + v[:, 2:3] * self.n

    def subset(self, idx: np.ndarray) -> "Frame":
        f = Frame.__new__(Frame)
        f.s, f.t, f.n = self.s[idx], self.t[idx], self.n[idx]
        return f


def reflect(wo: np.ndarray) -> np.ndarray:
    """Mirror reflection about local +z of local directions (n, 3)."""
    return np.stack([-wo[:, 0], -wo[:, 1], wo[:, 2]], axis=-1)


def half_vector(wo: np.ndarray, wi: np.ndarray, eta: np.ndarray, lobe: np.ndarray) -> np.ndarray:
    """Microfacet normals (n, 3) of sampled BSDF events in the local shading frame (z = normal),
    from the event the sample reported (kernels.bsdf_kernels.LOBE_*, exported by the path
    engine): wo, wi (n, 3) unit directions to the viewer and to the next vertex, eta (n,) the
    event's relative IOR (the IOR on wi's side over wo's).

    Reflection: normalize(wo + wi); transmission: the generalised half-vector
    normalize(wo + eta wi); both turned to the normal's side (z >= 0). A delta event gives the
    shading normal itself. Diffuse events have no microfacet: their rows are normalize(wo + wi)."""
    from .kernels.bsdf_kernels import LOBE_DELTA_T, LOBE_GLOSSY_T

    t = (lobe == LOBE_GLOSSY_T) | (lobe == LOBE_DELTA_T)
    h = wo + np.where(t, eta, 1.0)[:, None] * wi
    h = h / np.maximum(np.linalg.norm(h, axis=1, keepdims=True), 1e-300)
    return np.where(h[:, 2:3] < 0.0, -h, h)
