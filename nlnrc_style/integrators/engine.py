"""The vertex step every integrator is built from, in named stages over a :class:`PathBatch`.

A vertex is two halves around the integrator's own decision (style it, record it, gather
there):

* :meth:`VertexStep.arrive` - ``intersect`` and ``interaction``: the hit, the emission seen and
  its MIS weight, escaped environment light, occurrence counts (:class:`~.vertex.Vertices`);
* :meth:`VertexStep.light` (``light_sampling``, ``shadow``) and :meth:`VertexStep.scatter`
  (``bsdf_sampling``, ``compact``): next-event estimation into an accumulator, then BSDF
  sampling with Russian roulette into the next :class:`PathBatch` (with its events).

:meth:`VertexStep.branch` is the second half from gathered vertices (the first step of a path
tree's child, a smooth vertex of a cached chain, a final gather). The base tracer runs the same
stages fused in one compiled kernel (``kernels.path_kernels.shade``).
"""

from __future__ import annotations

import numpy as np

from ..interaction import env_mis_weight
from ..kernels import path_kernels as K
from ..kernels import texture_kernels as TK
from ..kernels.bundles import Aovs, Materials
from .batch import PathBatch, PathState
from .stats import Timer
from .vertex import Vertices


class VertexStep:
    """The stages of a vertex for the integrator ``owner`` (its scene, tracer and stats).

    ``stylize_light(batch, rows, le, ytri, y, sd, counts, origin)`` (optional) returns the radiance
    light samples bring from emitter points (c(Le) of the control-variate convention), counting
    its style evaluations into ``counts`` (per tree root) when given; ``origin`` : the sampling
    vertices' positions."""

    def __init__(self, owner, stylize_light=None):
        self.owner = owner
        self.stylize_light = stylize_light

    @property
    def scene(self):
        return self.owner.scene

    def arrive(self, batch: PathBatch, count_em: bool, aov: Aovs | None = None) -> Vertices:
        """Intersect the batch's rays and build their interactions; occurrence counts of the
        hit materials go up by one and the tone state walks the prefix tree. With ``aov`` the
        first-hit AOVs go to its rows ``batch.root``."""
        sc, st = self.scene, self.owner.stats
        with Timer(st, "intersect"):
            hits = self.owner.tracer.intersect(batch.o32, batch.d32, batch.tmax32)
            st.rays["camera" if batch.depth == 0 else "bounce"] += len(batch)
        cam = sc.camera
        with Timer(st, "interaction"):
            p, ng, frame, wo_l, mat, shape, emit, le, w_b = K.interact_terms(
                hits.tri, hits.u, hits.v, hits.t, batch.d, batch.prev_pdf, batch.prev_delta, count_em, sc.geo,
                sc.lights, aov is not None, batch.root, aov if aov is not None else _NO_AOV, sc.mat_albedo,
                cam.origin, cam.forward)
            v = Vertices(hits.tri, hits.u, hits.v, hits.t, batch.d, p, ng, frame, wo_l, mat, shape, emit, le, w_b,
                         batch.depth, mat, sc.mats)
            if sc.textured:
                self.texture(v, batch.root if aov is not None else None, aov)
            occ, tone = batch.state.occ, batch.state.tone
            if occ is not None or tone is not None:
                hi = np.nonzero(mat >= 0)[0]
                if occ is not None:
                    occ[hi, mat[hi]] += 1
                if tone is not None:
                    self.owner.styling.lifter.walk(tone, hi, shape[hi], batch.prev_delta[hi])
        return v

    def texture(self, v: Vertices, root: np.ndarray | None, aov: Aovs | None) -> None:
        """Give the textured hits of ``v`` rows of their own (Vertices.row, .mats) and, with
        ``aov``, their textured albedo in the AOV rows ``root``."""
        sc = self.scene
        back = K.back_hits(v.tri, v.u, v.v, v.d, sc.geo) if sc.perturbed else np.zeros(len(v.tri), bool)
        row, code, prm, smooth, albedo = TK.texture_rows(v.tri, v.u, v.v, v.p, v.mat, sc.mats, v.frame, v.ng, back,
                                                         sc.geo.tri_p)
        v.row, v.mats = row, Materials(code, prm, smooth, albedo, sc.mats.tex)
        if aov is not None:
            t = np.nonzero(row >= len(sc.mats.code))[0]
            aov.albedo[root[t]] = albedo[row[t]]

    def escaped(self, batch: PathBatch, v: Vertices, count_em: bool, weighted: bool = True):
        """(rows, radiance (m, 3)) of the rays that left the scene: the environment's MIS-weighted
        radiance (times beta when ``weighted``), or None when there is none to add."""
        sc = self.scene
        if sc.env is None or not count_em:
            return None
        mi = np.nonzero(v.mat < 0)[0]
        if not len(mi):
            return None
        d = v.d[mi]
        w = env_mis_weight(batch.prev_pdf[mi], batch.prev_delta[mi], len(sc.emitters), sc.env, d)
        if not weighted:
            return mi, sc.env.eval(d) * w[:, None]
        return mi, batch.beta[mi] * sc.env.eval(d) * w[:, None]

    def light(self, batch: PathBatch, v: Vertices, mat: np.ndarray, beta: np.ndarray, sink: np.ndarray,
              rows: np.ndarray, stylize: bool = True, counts: np.ndarray | None = None,
              lattice: np.ndarray | None = None):
        """Light sampling at the vertices with ``mat`` >= 0: adds f w Le / pdf (times ``beta``)
        to ``sink[rows]`` where the shadow ray is not blocked; ``counts`` : per-root counter of
        the emitter styles applied (None: not counted); ``lattice`` (batch rows,) int64: each
        row's point of its key's shifted lattice (kernels.path_kernels.sample_emitter).

        Returns the light samples' event, or None without emitters: (batch rows (m,) of the
        samples that can contribute, their emitter triangle (m,) (-1: not an area light), the
        light point (m, 3), unoccluded (m,) bool)."""
        sc, st = self.scene, self.owner.stats
        if not len(sc.emitters):
            return None
        with Timer(st, "light_sampling"):
            fw, le, ytri, y, so, sd, stmax, valid = K.light_terms(
                batch.key, v.depth, v.p, v.ng, v.frame, v.wo_l, v.rows_of(mat), beta, v.mats or sc.mats, sc.lights,
                sc.geo, sc.extent, lattice)
            live = K.compact_index(valid)
            if len(live) and stylize and self.stylize_light is not None:
                le = self.stylize_light(batch, live, le, ytri, y, sd, counts, origin=v.p)
            so32, sd32, st32 = K.gather_rays(live, so, sd, stmax)
        occ = np.zeros(0, bool)
        with Timer(st, "shadow"):
            if len(live):
                occ = self.owner.tracer.occluded(so32, sd32, st32)
                st.rays["shadow"] += len(live)
                K.add_unoccluded_product(sink, rows, live, occ, fw, le)
        return live, ytri[live], y[live], ~occ

    def scatter(self, batch: PathBatch, v: Vertices, mat: np.ndarray, beta: np.ndarray, rr_active: bool,
                **carry) -> PathBatch:
        """BSDF sampling (with Russian roulette when ``rr_active``) at the vertices with ``mat``
        >= 0, throughput ``beta``; returns the paths that go on, one depth further, with their
        events. ``carry`` overrides the slot / root / ref / state the new batch takes rows of."""
        sc, st = self.scene, self.owner.stats
        with Timer(st, "bsdf_sampling"):
            out = K.scatter(batch.key, v.depth, v.p, v.ng, v.frame, v.wo_l, v.rows_of(mat), beta, batch.eta,
                            v.mats or sc.mats, rr_active, sc.extent)
        with Timer(st, "compact"):
            return batch.continued(out, K.compact_index(out[6]), **carry)

    def branch(self, v: Vertices, vkeys: np.ndarray, rows: np.ndarray, sink: np.ndarray, root: np.ndarray,
               state: PathState, rr_active: bool, child: np.ndarray | None = None, salt: int = 0,
               ref: np.ndarray | None = None, counts: np.ndarray | None = None) -> PathBatch | None:
        """Light sampling into ``sink`` (m, 3) and one BSDF sample, throughput 1, from the vertices
        ``rows`` (m,) of ``v``: vertex i adds to ``sink[i]`` and has tree root ``root[i]``, path
        state row i of ``state`` and block reference ``ref[i]``. Its random stream is
        ``vkeys[rows[i]]`` (the keys of v's rows), or that key's child stream ``child[i]`` with
        ``salt`` (kernels.path_kernels.child_keys).

        Returns the sub-paths that go on (slot = their row of ``sink``) or None when none does."""
        src, g, mat_a = self._sources(v, vkeys, rows, root, state, child, salt, ref)
        ones = np.ones((len(rows), 3))
        self.light(src, g, mat_a, ones, sink, src.slot, counts=counts)
        nxt = self.scatter(src, g, mat_a, ones, rr_active)
        return nxt if len(nxt) else None

    def light_at(self, v: Vertices, vkeys: np.ndarray, rows: np.ndarray, sink: np.ndarray, root: np.ndarray,
                 state: PathState, child: np.ndarray, salt: int, ref: np.ndarray | None = None) -> None:
        """Light sampling alone from the vertices ``rows`` (m,) of ``v`` into ``sink`` (m, 3): a
        vertex repeated K times with ``child`` 0 .. K-1 takes the K points of one randomly
        shifted lattice over the light's samples (the shift from ``vkeys[rows[i]]``'s stream
        ``salt``), which spread evenly where K independent samples would clump."""
        src, g, mat_a = self._sources(v, vkeys, rows, root, state, np.zeros(len(rows), np.int64), salt, ref)
        self.light(src, g, mat_a, np.ones((len(rows), 3)), sink, src.slot, lattice=np.ascontiguousarray(child))

    def _sources(self, v, vkeys, rows, root, state, child, salt, ref):
        """The vertices ``rows`` of ``v`` gathered into a batch of their own (:meth:`branch`)."""
        m = len(rows)
        with Timer(self.owner.stats, "tree_gather"):
            pa, nga, fra, woa, row_a, _, keys = K.gather_vertices(rows, v.p, v.ng, v.frame, v.wo_l,
                                                                  v.rows_of(v.mat), v.le, vkeys)
            mat_a = row_a if v.row is None or v.row is v.mat else v.mat[rows]
            if child is not None:
                keys = K.child_keys(keys, child, salt)
        g = Vertices(None, None, None, None, None, pa, nga, fra, woa, mat_a, None, None, None, None, v.depth, row_a,
                     v.mats)
        src = PathBatch(None, None, None, None, None, keys, np.arange(m), root,
                        np.full(m, -1, np.int64) if ref is None else ref, None, np.ones(m), None, None, state, v.depth)
        return src, g, mat_a


_NO_AOV = Aovs(np.zeros((1, 3)), np.zeros((1, 3)), np.zeros(1), np.zeros(1, np.int64))
