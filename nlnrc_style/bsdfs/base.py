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

A *kind* (one class per plugin, e.g. ``diffuse``) parses its parameters (:meth:`resolve`) and
packs each material into one row of floats (:meth:`pack`, layout in
:mod:`..kernels.bsdf_kernels`). The maths runs in compiled per-ray functions shared with the
integrators; the methods here are their batch front-ends, taking ``m`` (n,) int, each hit's row.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from ..errors import ConfigError
from ..kernels import bsdf_kernels as K
from ..scene.params import ParamSpec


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
    """Base class of a BSDF plugin. Subclasses set ``name``, ``code``, ``params``, ``resolve``, ``pack``."""

    name: ClassVar[str] = ""
    code: ClassVar[int] = -1
    #: Parameter specs of the plugin, Mitsuba names.
    params: ClassVar[dict[str, ParamSpec]] = {}
    #: True if the BSDF has a non-delta lobe, so light sampling (NEE) is worth doing.
    has_smooth: ClassVar[bool] = True
    #: True if a delta lobe (a smooth specular coat) lies over the non-delta one, so that the
    #: radiance leaving the surface is a sharp function of the view direction.
    delta_coat: ClassVar[bool] = False
    #: Parameters a texture may drive (as in Mitsuba): name -> the (first slot, channels) of the
    #: packed row it writes.
    textured: ClassVar[dict[str, tuple[tuple[int, int], ...]]] = {}
    #: The textured parameter that is also the material's albedo (AOV, cache input), if any.
    albedo_param: ClassVar[str | None] = None
    #: Parameters whose texture makes the lobe anisotropic at some hits (the frame needs tangents).
    aniso_textures: ClassVar[tuple[str, ...]] = ("alpha_u", "alpha_v")

    def __init__(self, materials: list[dict[str, np.ndarray]]):
        self.count = len(materials)
        self.packed = np.stack([self.pack(m) for m in materials])
        self.albedo_table = np.stack([np.clip(np.asarray(m["albedo_aov"], np.float64), 0.0, 1.0)
                                      for m in materials])
        self.roughness_table = np.array([float(self.roughness_of(m)) for m in materials])
        # Per material (a blend's depend on its nested BSDFs): has a non-delta lobe; a delta coat.
        self.smooth_table = np.array([bool(m.get("has_smooth", self.has_smooth)) for m in materials])
        self.delta_coat_table = np.array([bool(m.get("delta_coat", self.delta_coat)) for m in materials])
        # Anisotropic rows (alpha_u != alpha_v) need the shape's tangent frame; others are
        # invariant under a rotation about the normal.
        self.anisotropic_table = np.array([bool(m.get("textured_aniso") or "au" in m and "av" in m
                                                and float(m["au"]) != float(m["av"])) for m in materials])

    @classmethod
    def bindings(cls, name: str, texture, row: dict) -> list:
        """The :class:`~nlnrc_style.scene.textures.Binding` list of a texture driving parameter
        ``name`` of the resolved material ``row``."""
        from ..scene.textures import Binding

        return [Binding(texture, slot, nch, albedo=name == cls.albedo_param) for slot, nch in cls.textured[name]]

    @classmethod
    def resolve(cls, values: dict, key: str) -> dict[str, np.ndarray]:
        """Turn parsed parameters into the named values of one material (plus ``albedo_aov``)."""
        raise NotImplementedError

    @classmethod
    def pack(cls, row: dict) -> np.ndarray:
        """Pack resolved values into a float row of length ``NPARAM``."""
        raise NotImplementedError

    @classmethod
    def roughness_of(cls, row: dict) -> float:
        """Scalar roughness in [0, 1]: 0 for delta lobes, 1 for diffuse."""
        return 1.0

    def _args(self, m):
        m = np.asarray(m, dtype=np.int64)
        return np.full(len(m), self.code, dtype=np.int64), np.ascontiguousarray(self.packed[m])

    def sample(self, m, wo, u_lobe, u2) -> BSDFSample:
        codes, prms = self._args(m)
        wi, w, pdf, delta, eta = K.sample_batch(codes, prms, np.ascontiguousarray(wo, np.float64),
                                                np.ascontiguousarray(u_lobe, np.float64),
                                                np.ascontiguousarray(u2, np.float64))
        return BSDFSample(wi, w, pdf, delta, eta)

    def eval_pdf(self, m, wo, wi) -> tuple[np.ndarray, np.ndarray]:
        codes, prms = self._args(m)
        return K.eval_pdf_batch(codes, prms, np.ascontiguousarray(wo, np.float64),
                                np.ascontiguousarray(wi, np.float64))

    def eval(self, m, wo, wi) -> np.ndarray:
        return self.eval_pdf(m, wo, wi)[0]

    def pdf(self, m, wo, wi) -> np.ndarray:
        return self.eval_pdf(m, wo, wi)[1]

    def albedo(self, m) -> np.ndarray:
        """View-independent albedo AOV in [0, 1], (n, 3)."""
        return self.albedo_table[m]

    def roughness(self, m) -> np.ndarray:
        return self.roughness_table[m]


def _row(*parts) -> np.ndarray:
    out = np.zeros(K.NPARAM)
    flat = np.concatenate([np.atleast_1d(np.asarray(p, dtype=np.float64)) for p in parts])
    out[:len(flat)] = flat
    return out


def microfacet_params(alpha_doc: str = "isotropic roughness (default 0.1)") -> dict[str, ParamSpec]:
    """The roughness parameters of Mitsuba's rough plugins: alpha or alpha_u / alpha_v,
    distribution (Mitsuba's default beckmann), sample_visible."""
    return {
        "alpha": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True, doc=alpha_doc),
        "alpha_u": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True),
        "alpha_v": ParamSpec("float", None, lo=0.0, hi=4.0, lo_open=True),
        "distribution": ParamSpec("str", "beckmann", choices=("beckmann", "ggx"), doc="as Mitsuba"),
        "sample_visible": ParamSpec("bool", True, doc="accepted; visible normals are always sampled"),
    }


def resolve_alpha(values: dict, key: str) -> tuple[float, float]:
    """(alpha_u, alpha_v) from parsed ``microfacet_params`` values (default 0.1, as Mitsuba):
    either ``alpha`` or both of ``alpha_u`` / ``alpha_v``."""
    if "alpha" in values and ("alpha_u" in values or "alpha_v" in values):
        raise ConfigError("give either 'alpha' or 'alpha_u'/'alpha_v', not both", key)
    if ("alpha_u" in values) != ("alpha_v" in values):
        raise ConfigError("'alpha_u' and 'alpha_v' must be given together", key)
    a = values.get("alpha", 0.1)
    return float(values.get("alpha_u", a)), float(values.get("alpha_v", a))
