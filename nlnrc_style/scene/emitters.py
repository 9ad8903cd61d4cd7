"""Emitters: ``area`` (one-sided, on a shape), ``constant`` (environment), ``point``,
``directional`` (a light at infinity: parallel rays of constant irradiance).

Light sampling picks an emitter uniformly (as Mitsuba does), then a point / direction on it.
Densities are returned per unit solid angle at the receiving point, including the 1/n_emitters
selection probability; point and directional lights are delta (MIS weight 1).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..warps import INV_FOUR_PI, square_to_uniform_sphere, square_to_uniform_triangle


@dataclass
class AreaEmitter:
    """Area light on shape ``shape``; ``tris`` are its global triangle indices."""

    shape: int
    radiance: np.ndarray  # (3,)
    tris: np.ndarray  # (k,) int64
    cdf: np.ndarray  # (k,) cumulative area, last = total
    area: float
    kind: str = "area"


@dataclass
class ConstantEmitter:
    radiance: np.ndarray  # (3,)
    kind: str = "constant"


@dataclass
class PointEmitter:
    position: np.ndarray  # (3,)
    intensity: np.ndarray  # (3,) W/sr
    kind: str = "point"


@dataclass
class DirectionalEmitter:
    """Light arriving along the unit ``direction`` (the way it travels) with ``irradiance`` (3,)
    W/m^2 on a surface facing it, as Mitsuba's ``directional``."""

    direction: np.ndarray  # (3,) unit
    irradiance: np.ndarray  # (3,)
    kind: str = "directional"


@dataclass
class SpotEmitter:
    """Point light at ``position`` shining along the unit ``axis``, as Mitsuba's ``spot``: the
    intensity (3,) W/sr at the centre, full within ``beam_width``, falling linearly in angle to
    zero at ``cutoff`` (radians)."""

    position: np.ndarray  # (3,)
    axis: np.ndarray  # (3,) unit
    intensity: np.ndarray  # (3,)
    cutoff: float
    beam_width: float
    kind: str = "spot"

    def falloff(self, cos_theta: np.ndarray) -> np.ndarray:
        """Intensity scale (n,) for directions at cos_theta (n,) to the axis."""
        c = np.clip(cos_theta, -1.0, 1.0)
        ramp = (self.cutoff - np.arccos(c)) / (self.cutoff - self.beam_width)
        return np.where(c > np.cos(self.cutoff), np.where(c >= np.cos(self.beam_width), 1.0, ramp), 0.0)


def sample_area(em: AreaEmitter, tri_p: np.ndarray, tri_ng: np.ndarray, u_tri: np.ndarray, u2: np.ndarray):
    """Uniform point on an area emitter.

    u_tri : (n,) picks the triangle by area ; u2 : (n, 2). Returns ``(p, n, tri)`` with p, n (n, 3)."""
    t = np.searchsorted(em.cdf, u_tri * em.area, side="right")
    t = np.minimum(t, len(em.tris) - 1)
    tri = em.tris[t]
    b = square_to_uniform_triangle(u2)
    v = tri_p[tri]
    p = (1.0 - b[:, 0] - b[:, 1])[:, None] * v[:, 0] + b[:, 0:1] * v[:, 1] + b[:, 1:2] * v[:, 2]
    return p, tri_ng[tri], tri


def sample_constant(u2: np.ndarray):
    """Uniform direction on the sphere; returns ``(wi (n, 3), pdf (n,))``."""
    return square_to_uniform_sphere(u2), np.full(len(u2), INV_FOUR_PI)
