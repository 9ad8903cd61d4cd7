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
    """Area light on shape ``shape``; ``tris`` are its global triangle indices; with ``texture``
    (a scene.textures.Texture) its radiance at a point is the texture's value at the point's uv,
    and ``radiance`` is the texture's mean."""

    shape: int
    radiance: np.ndarray  # (3,)
    tris: np.ndarray  # (k,) int64
    cdf: np.ndarray  # (k,) cumulative area, last = total
    area: float
    kind: str = "area"
    texture: object | None = None


@dataclass
class ConstantEmitter:
    radiance: np.ndarray  # (3,)
    kind: str = "constant"

    def eval(self, d: np.ndarray) -> np.ndarray:
        """Radiance (n, 3) along world directions d (n, 3): the constant."""
        return np.broadcast_to(self.radiance, (len(d), 3)).copy()

    def pdf(self, d: np.ndarray) -> np.ndarray:
        """Light-sampling density (n,) of directions d (uniform on the sphere)."""
        return np.full(len(d), INV_FOUR_PI)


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


@dataclass
class EnvmapEmitter:
    """An equirectangular environment map, as Mitsuba's ``envmap`` (conventions and sampling in
    :mod:`~nlnrc_style.kernels.env_kernels`).

    img : (H, W + 1, 3) float64 linear radiance, column W = column 0 ; cdf : the sampling CDFs ;
    meta : (20,) world-to-local (9), local-to-world (9), scale, 1 (a map; the kernels' dummy has
    0) ; radiance : (3,) the mean radiance over the sphere (for reports and the cache's normalisation)."""

    img: np.ndarray
    cdf: np.ndarray
    meta: np.ndarray
    radiance: np.ndarray
    filename: str = ""
    kind: str = "envmap"

    @classmethod
    def build(cls, bitmap: np.ndarray, to_world: np.ndarray, scale: float, filename: str = "") -> "EnvmapEmitter":
        """From a linear RGB bitmap (H, W, 3) (H >= 3, W >= 2), the 4x4 ``to_world`` and ``scale``."""
        bm = np.asarray(bitmap, np.float64)[..., :3]
        h, w = bm.shape[:2]
        img = np.ascontiguousarray(np.concatenate([bm, bm[:, :1]], axis=1))
        lum = img @ np.array([0.212671, 0.715160, 0.072169])
        corners = 0.25 * (lum[:-1, :-1] + lum[:-1, 1:] + lum[1:, :-1] + lum[1:, 1:])
        corners = np.maximum(corners, 0.0) + 1e-3 * max(float(np.mean(np.maximum(lum, 0.0))), 1e-12)
        sin_c = np.sin((np.arange(h - 1) + 0.5) / (h - 1) * np.pi)
        wts = corners * sin_c[:, None]
        rows = wts.sum(axis=1)
        marginal = np.concatenate([[0.0], np.cumsum(rows)]) / rows.sum()
        cond = np.concatenate([np.zeros((h - 1, 1)), np.cumsum(wts, axis=1)], axis=1) / rows[:, None]
        marginal[-1] = 1.0
        cond[:, -1] = 1.0
        cdf = np.ascontiguousarray(np.concatenate([marginal, cond.ravel()]))
        l2w = np.asarray(to_world, np.float64)[:3, :3]
        meta = np.concatenate([np.linalg.inv(l2w).ravel(), l2w.ravel(), [scale, 1.0]])
        # mean radiance over the sphere: rows weighted by their solid angle
        sin_r = np.sin(np.arange(h) / (h - 1) * np.pi)
        mean = scale * (bm * sin_r[:, None, None]).sum(axis=(0, 1)) / max(sin_r.sum() * w, 1e-300)
        return cls(img, cdf, meta, mean, filename)

    def eval(self, d: np.ndarray) -> np.ndarray:
        """Radiance (n, 3) along world directions d (n, 3)."""
        from ..kernels import env_kernels as EK

        return EK.eval_batch(self.img, self.meta, np.ascontiguousarray(d, np.float64))

    def pdf(self, d: np.ndarray) -> np.ndarray:
        """Light-sampling density (n,) of world directions d (n, 3) (without the emitter choice)."""
        from ..kernels import env_kernels as EK

        return EK.pdf_batch(self.img, self.cdf, self.meta, np.ascontiguousarray(d, np.float64))

    def sample(self, u2: np.ndarray):
        """Directions (n, 3) and densities (n,) for uniforms u2 (n, 2)."""
        from ..kernels import env_kernels as EK

        return EK.sample_batch(self.img, self.cdf, self.meta, np.ascontiguousarray(u2, np.float64))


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
