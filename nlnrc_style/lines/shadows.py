"""Shadow lines: the light connection extends the auxiliary paths too (supplemental S1.4: "as the
base path is extended by BSDF sampling or next-event estimation").

A line type with ``metric: shadow`` detects at vertices of its ``depths`` on the light connection
that leaves them. The base's light sample there (the one its next-event estimation takes: the
same kernel, key and depth) is the conditional event that is kept: each auxiliary path that
reached a surface of the base's shape, its normal within ``prune_normal_deg`` of the base's (the
rule by which auxiliary edges go on), connects its own vertex to the same emitter point, or
along the same direction for a light at infinity. A candidate is *lit* when its connection is
unoccluded and leaves on the same side of its surface as the base's. The frame's ``lit`` field
holds 1 / 0, and -1 for paths that are no candidates; the pair search's ``shadow`` metric fires on
a lit-unlit pair, so the line follows the edge of a cast shadow (both sides of it, within the
stencil) and of an attached shadow on a curved surface. It is drawn like every line type: the
path ends at the vertex with the line's colour, or its throughput is scaled.

Vertices whose base has no light sample that could contribute (the light behind the surface, a
delta BSDF) draw no shadow line.
"""

from __future__ import annotations

import numpy as np

from ..integrators.stats import Timer
from ..kernels import line_kernels as LK
from ..kernels import path_kernels as K


def write_lit(spec, batch, rows: np.ndarray, v, f: np.ndarray) -> None:
    """The ``lit`` field of frames ``f`` (m, WIDTH, 1 + N) (layout ``spec.layout``, candidates
    already written) of the vertices ``rows`` of ``batch`` (interactions ``v``), for the
    auxiliary frames ``spec`` of integrator ``spec.owner``."""
    owner, L = spec.owner, spec.layout
    sc, st = owner.scene, owner.stats
    m = len(rows)
    f[:, L.LIT] = -1.0
    if not len(sc.emitters) or not m:
        return
    with Timer(st, "shadow_lines"):
        # The base's own light sample: next-event estimation's kernel, key and depth.
        _, _, ytri, y, so, sd, stmax, valid = K.light_terms(
            batch.key[rows], batch.depth, v.p[rows], v.ng[rows], v.frame[rows], v.wo_l[rows], v.rows_of(v.mat)[rows],
            np.ones((m, 3)), v.mats or sc.mats, sc.lights, sc.geo, sc.extent)
        vi = K.compact_index(valid)
        if not len(vi):
            return
        ri, ci, o32, d32, t32, cand = LK.light_rays(f, L.offsets, vi, y[vi], sd[vi], stmax[vi], ytri[vi], sc.geo.tri_ng,
                                                    sc.extent, spec.cos_prune)
        bo32, bd32, bt32 = K.gather_rays(vi, so, sd, stmax)
    with Timer(st, "shadow"):
        occ_b = owner.tracer.occluded(bo32, bd32, bt32, scratch_tmax=True)
        occ_a = owner.tracer.occluded(o32, d32, t32, scratch_tmax=True) if len(ri) else np.zeros(0, bool)
        st.rays["shadow_aux"] += len(vi) + len(ri)
    lit = np.where(cand, 0.0, -1.0)  # (k, 1 + N): candidates unlit until a connection is traced
    lit[:, 0] = ~occ_b
    lit[ri, ci] = ~occ_a
    f[vi, L.LIT] = lit
