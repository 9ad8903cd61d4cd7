"""``blendbsdf``: Mitsuba's linear blend of two nested BSDFs, (1 - weight) first + weight second,
with a constant or textured ``weight`` (a one-channel lookup, clamped to [0, 1]).

The scene loader builds it (:meth:`~nlnrc_style.scene.loader._Builder.bsdf`): the nested BSDFs
are materials of their own whose table rows the blend's row names; see the BLEND layout in
:mod:`..kernels.bsdf_kernels`. Sampling picks a nested BSDF by the weight; a non-delta sample
carries the blend's whole eval and pdf (Mitsuba returns the picked BSDF's, which MIS against
light sampling turns into a bias where the nested pdfs differ; the expected images agree
otherwise). Supported inside: any BSDF but a blend, a mask or a bump or normal map, textured
ones included (a textured hit writes their rows after its own, see
kernels.texture_kernels.textured_row); both nested BSDFs twosided or neither.
"""

from __future__ import annotations

import numpy as np

from ..kernels import bsdf_kernels as K
from ..scene.params import REQUIRED, ParamSpec
from .base import BSDFKind, _row


class BlendBSDF(BSDFKind):
    name = "blendbsdf"
    code = K.BLEND
    params = {"weight": ParamSpec("float", REQUIRED, lo=0.0, hi=1.0, doc="0: the first BSDF, 1: the second")}
    textured = {"weight": ((0, 1),)}

    def __init__(self, materials):
        super().__init__(materials)
        #: (count, 2, NPARAM): the nested BSDFs' packed rows, for the batch front-end.
        self.child_prm = np.stack([m["child_prm"] for m in materials])

    @classmethod
    def resolve_blend(cls, weight: float, children: list[tuple[int, int, dict, type[BSDFKind]]]) -> dict:
        """The resolved blend of ``children``: (kernel code, table row (material id), resolved
        row, kind) of the first and the second nested BSDF."""
        w = float(weight)
        mix = (1.0 - w, w)
        rows = [c[2] for c in children]
        kinds = [c[3] for c in children]
        return {
            "weight": np.float64(w), "codes": [c[0] for c in children], "ids": [c[1] for c in children],
            "child_prm": np.stack([k.pack(r) for k, r in zip(kinds, rows, strict=True)]),
            "albedo_aov": sum(a * np.asarray(r["albedo_aov"], np.float64) for a, r in zip(mix, rows, strict=True)),
            "roughness": sum(a * float(k.roughness_of(r)) for a, k, r in zip(mix, kinds, rows, strict=True)),
            "textured_aniso": any(bool(r.get("textured_aniso")) or ("au" in r and "av" in r
                                                                   and float(r["au"]) != float(r["av"]))
                                  for r in rows),
            "has_smooth": any(bool(r.get("has_smooth", k.has_smooth)) for k, r in zip(kinds, rows, strict=True)),
            "delta_coat": any(bool(r.get("delta_coat", k.delta_coat)) for k, r in zip(kinds, rows, strict=True)),
        }

    @classmethod
    def pack(cls, row):
        (c0, c1), (r0, r1) = row["codes"], row["ids"]
        return _row(row["weight"], c0, r0, c1, r1)

    @classmethod
    def roughness_of(cls, row):
        return min(1.0, float(row["roughness"]))

    def _args(self, m):
        """Codes and a parameter table for the batch kernels: rows [0, n) the blends of ``m``, each
        naming its two nested rows, appended after them."""
        m = np.asarray(m, dtype=np.int64)
        n = len(m)
        prm = np.concatenate([self.packed[m], self.child_prm[m].reshape(2 * n, -1)])
        prm[:n, 2] = n + 2 * np.arange(n)
        prm[:n, 4] = n + 2 * np.arange(n) + 1
        return np.full(n, self.code, dtype=np.int64), np.ascontiguousarray(prm)
