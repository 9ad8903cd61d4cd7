"""BSDF interface: sample / eval / pdf in the local shading frame, vectorised over materials.

Conventions (written once, used by every BSDF):

* Directions are local (n, 3) unit vectors, +z is the shading normal. ``wo`` points toward the
  viewer (where the path came from), ``wi`` toward the sampled / light direction.
* ``eval(wo, wi)`` returns ``f(wo, wi) * |cos theta_i|`` (the cosine of ``wi`` is included, as in
  Mitsuba), shape (n, 3) linear RGB.
* ``sample`` returns ``weight = eval / pdf`` for non-delta lobes, and the lobe's throughput for
  delta lobes (flagged in ``delta``; their ``pdf`` is 1 and takes no part in MIS).
* ``pdf`` is per unit solid angle of ``wi`` and covers the non-delta lobes only.
* Radiance transport: refraction scales by ``1 / eta_it**2``; ``eta`` is the relative index the
  path crossed (1 for reflection), used by Russian roulette.

A *kind* (one class per plugin, e.g. ``diffuse``) holds the parameter tables of all materials of
that kind; calls take ``m`` (n,) int, the row of each hit's material in those tables, so one call
shades every hit of a kind.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..params import ParamSpec


@dataclass(frozen=True)
class BSDFSample:
    """Result of sampling n BSDFs.

    wi : (n, 3) local ; weight : (n, 3) ; pdf : (n,) ; delta : (n,) bool ; eta : (n,)
    """

    wi: np.ndarray
    weight: np.ndarray
    pdf: np.ndarray
    delta: np.ndarray
    eta: np.ndarray


class BSDFKind:
    """Base class of a BSDF plugin. Subclasses set ``name``, ``params`` and the three methods."""

    name: ClassVar[str] = ""
    #: Parameter specs of the plugin, Mitsuba names.
    params: ClassVar[dict[str, ParamSpec]] = {}
    #: True if the BSDF has a non-delta lobe, so light sampling (NEE) is worth doing.
    has_smooth: ClassVar[bool] = True

    def __init__(self, materials: list[dict[str, np.ndarray]]):
        self.count = len(materials)
        self.tables = {k: np.stack([np.asarray(m[k], dtype=np.float64) for m in materials])
                       for k in materials[0]}

    @classmethod
    def resolve(cls, values: dict, key: str) -> dict[str, np.ndarray]:
        """Turn parsed parameters into the numeric table row of one material (override to derive)."""
        return {k: np.asarray(v, dtype=np.float64) for k, v in values.items()}

    def sample(self, m, wo, u_lobe, u2) -> BSDFSample:  # pragma: no cover - interface
        raise NotImplementedError

    def eval(self, m, wo, wi) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def pdf(self, m, wo, wi) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def albedo(self, m) -> np.ndarray:
        """View-independent albedo AOV in [0, 1], (n, 3)."""
        return np.clip(self.tables.get("albedo_aov", np.ones((self.count, 3)))[m], 0.0, 1.0)

    def roughness(self, m) -> np.ndarray:
        """Scalar roughness in [0, 1] per hit, (n,); 0 for delta lobes, 1 for diffuse."""
        return np.ones(len(m))

    def _t(self, key: str, m: np.ndarray) -> np.ndarray:
        return self.tables[key][m]


def zero_sample(n: int) -> BSDFSample:
    """A batch of failed samples (weight 0)."""
    return BSDFSample(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros(n, bool), np.ones(n))
