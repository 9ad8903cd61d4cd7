"""Auxiliary path frames of feature lines (supplemental S1.4), as per-path blocks.

At the camera a base path draws ``n_aux`` stratified image-space offsets in the disk of the
largest active stencil; each offset is a camera ray of its own that shares the base ray's lens
sample. Every BSDF edge the base path takes extends each live auxiliary path by one edge that
keeps the base event (:func:`~nlnrc_style.lines.transport.continue_directions`: half-vector
transport for microfacet events, the same branch for delta events, the minimal rotation for
diffuse ones; or West 2021's cone with ``method: west2021``). An auxiliary path is pruned when it
hits another shape than the base, when its normal turns more than ``prune_normal_deg`` from the
base's, and (for line types detected deeper) when it would have drawn a line against the base at
an earlier vertex. At the depths shadow lines detect at, the base's light connection extends them
too (:mod:`~nlnrc_style.lines.shadows`).

A frame is one node of a :class:`~nlnrc_style.integrators.batch.BlockPool`: for the base (row 0)
and each auxiliary path (rows 1..n_aux), the columns of :class:`Layout`. Children of a path-tree
vertex reference their parent's node, so the frames of a path cost O(n_aux x depth), shared by all
its descendants. Frames exist only up to the deepest depth a line type detects at.
"""

from __future__ import annotations

import math

import numpy as np

from ..errors import ConfigError
from ..integrators.batch import NO_BLOCK, BlockSpec
from ..integrators.stats import Timer
from ..kernels import line_kernels as LK
from ..kernels import path_kernels as K
from ..kernels.texture_kernels import LUM
from .layout import AuxView, Layout
from .shadows import write_lit
from .stencil import strata_grid
from .transport import continue_directions

SALT_AUX = 0xA0C5
# Event bits of the BSDF lobes (kernels.bsdf_kernels.LOBE_*: none, diffuse, glossy R / T, delta R / T).
_LOBE_BITS = np.array([0, Layout.EVENT_DIFFUSE, Layout.EVENT_GLOSSY, Layout.EVENT_GLOSSY, Layout.EVENT_DELTA,
                       Layout.EVENT_DELTA], np.int64)


def event_bits(lobe: np.ndarray | None, m: int) -> np.ndarray:
    """(m,) the Layout.EVENT_* bit of each lobe (LOBE_NONE and the camera, ``lobe`` None: 0)."""
    if lobe is None:
        return np.zeros(m, np.int64)
    return _LOBE_BITS[np.asarray(lobe, np.int64) + 1]


class AuxFrames(BlockSpec):
    """The per-path block of feature lines for integrator ``owner`` (its scene, tracer, stats).

    Parameters
    ----------
    n_aux : auxiliary paths per base path
    radius : bounding-disk radius of the offsets, in pixels
    max_depth : deepest vertex depth a line type detects at (frames stop there)
    method : "pairs" (event-preserving transport) or "west2021" (cone sampling of edges)
    prune_normal_deg : prune an auxiliary path whose shading normal is further than this from the
        base's (degrees)
    fired : ``fired(view, depth) -> (m, n_aux) bool`` the auxiliary paths that would draw a line
        against the base at a vertex of ``depth`` of a line type that detects deeper (they are
        dropped from later vertices), or None
    metrics : the metrics the line types read (the frames hold only their fields, and what
        extending the paths deeper reads); None: every field
    shadow_depths : the depths at which shadow lines detect (their frames get the ``lit`` field
        of the base's light connection: :mod:`~nlnrc_style.lines.shadows`)
    """

    def __init__(self, owner, n_aux: int, radius: float, max_depth: int, method: str = "pairs",
                 prune_normal_deg: float = 60.0, fired=None, metrics=None, shadow_depths=frozenset()):
        self.owner = owner
        self.n_aux = n_aux
        self.radius = radius
        self.max_depth = max_depth
        self.method = method
        self.cos_prune = math.cos(math.radians(prune_normal_deg))
        self.fired = fired
        self.shadow_depths = frozenset(shadow_depths)
        sc = owner.scene
        anisotropic = bool(np.any(sc.mat_aniso))
        self.layout = Layout() if metrics is None else Layout.for_lines(metrics, max_depth > 0, anisotropic)
        self.width = (n_aux + 1) * self.layout.WIDTH
        self.grid = strata_grid(n_aux)
        if sc.camera.ortho:
            raise ConfigError("feature lines need a perspective or thinlens camera (their depth threshold is "
                              "scaled by the pixel angle; orthographic is not supported yet)", "sensor.type")
        self.pixel_angle = 2.0 * sc.camera.tan_x / sc.width
        em = np.asarray(sc.lights.em_radiance).reshape(-1, 3) @ _LUM
        tri_em = np.asarray(sc.geo.tri_emitter)
        self.emit_lum = np.where(tri_em >= 0, em[np.maximum(tri_em, 0)] if len(em) else 0.0, 0.0)
        self._camera = None

    # -- the block contract ----------------------------------------------------------------------
    def rows(self, batch, hit_rows: np.ndarray) -> np.ndarray:
        """Frames are stored at every vertex up to ``max_depth``, misses included (a line between
        a surface and the background is drawn on both sides)."""
        if batch.depth > self.max_depth:
            return hit_rows[:0]
        return np.arange(len(batch))

    def set_camera(self, camera) -> None:
        """``camera(rows (m,), offset (m * n_aux, 2)) -> rays``: the camera rays of the auxiliary
        paths of the camera samples ``rows`` of the wavefront (each repeated n_aux times), as
        :func:`~nlnrc_style.integrators.base.camera_rays` returns them with an image offset."""
        self._camera = camera

    def write_initial(self, batch, out: np.ndarray) -> None:
        """Camera nodes: nothing is written (the offsets are a function of the path key, drawn at
        the first vertex; a camera node is a parent link only)."""
        if self._camera is None:
            raise RuntimeError("feature lines: the integrator gave the auxiliary frames no camera")

    def write_vertex(self, batch, rows: np.ndarray, v, parents: np.ndarray, out: np.ndarray) -> None:
        """Frames of the vertices ``rows`` of ``batch`` (interactions ``v``) into ``out`` (m,
        width): the base vertex, and each auxiliary path extended by one edge from the parent
        frame (nodes ``parents``)."""
        L, N = self.layout, self.n_aux
        m = len(rows)
        store = self.store()
        f = out.reshape(m, L.WIDTH, N + 1)
        first = batch.depth == 0
        with Timer(self.owner.stats, "aux_frames"):
            if first:
                cam, sc = self._camera, self.owner.scene
                c = sc.camera
                d64, o, d = LK.first_frames(
                    f, L.offsets, batch.key[rows], cam.flat[batch.root[rows]] // cam.spp, SALT_AUX, N, self.radius,
                    self.grid[0], self.grid[1], sc.width, sc.height, c.tan_x, c.tan_y, c.R, c.origin, c.near_clip,
                    c.kernel_aperture, c.focus_distance, c.rfilter.table)
            alb = _NO_ALBEDO
            if L.ALB >= 0:  # the luminance of each hit's albedo (its own row's when textured)
                mats = v.mats or self.owner.scene.mats
                alb = mats.albedo[np.maximum(v.rows_of(v.mat), 0)] @ _LUM
            LK.write_base(f, L.offsets, store, parents, first, rows, v.tri, v.t, v.p, v.frame, v.d, v.shape, v.mat,
                          alb, event_bits(None if first else batch.lobe[rows], m))
            # The auxiliary paths: one more edge each; those that do not go on are not valid here.
            if first:
                ri, ci = np.repeat(np.arange(m), N), np.tile(np.arange(1, N + 1), m)
                dist0 = np.zeros(len(ri))
            else:
                parent = store[parents]
                live, o, d = self._continue(batch, rows, parent)
                ri, ci = np.nonzero(live)
                o, d = o[ri, ci], d[ri, ci]
                ci = ci + 1
                dist0, d64 = parent[ri, L.DIST, ci], None
        if len(ri):
            self._trace(f, ri, ci, o, d, dist0, d64)
        if batch.depth in self.shadow_depths:
            write_lit(self, batch, rows, v, f)

    def store(self) -> np.ndarray:
        """The pool's nodes as frames (n_nodes, WIDTH, 1 + n_aux) (a view)."""
        data = self.owner.blocks.pool.data
        return data.reshape(len(data), self.layout.WIDTH, self.n_aux + 1)

    def view(self, refs: np.ndarray) -> AuxView:
        """The frames of block references ``refs`` (m,) (all >= 0)."""
        if np.any(refs == NO_BLOCK):
            raise ValueError("feature lines: a vertex without an auxiliary frame was tested")
        return AuxView(self.store(), refs, self.pixel_angle, self.emit_lum, self.layout)

    # -- the edges ------------------------------------------------------------------------------
    def _continue(self, batch, rows, parent):
        """(live (m, N), origins (m, N, 3), directions (m, N, 3)) of the auxiliary edges that
        follow the base edge the rows ``rows`` of ``batch`` took from the parent frame's vertex."""
        L = self.layout
        sc = self.owner.scene
        pview = AuxView(parent, None, self.pixel_angle, self.emit_lum, L)
        vec = pview.field
        p, n, dd = vec(L.P, 3), vec(L.N, 3), vec(L.D, 3)
        n_b, n_a = n[:, 0], n[:, 1:]
        live = (parent[:, L.VALID, 1:] > 0) & (parent[:, L.HIT, 1:] > 0)
        # Prune: another shape than the base, or a normal turned too far.
        live &= parent[:, L.SHAPE, 1:] == parent[:, L.SHAPE, :1]
        live &= np.einsum("mc,mkc->mk", n_b, n_a) >= self.cos_prune
        if self.fired is not None:
            live &= ~self.fired(pview, batch.depth - 1)
        wo = batch.d[rows]
        if self.method == "west2021":
            # West 2021's cone: the apex lies the path length back to the camera behind the base
            # vertex, along the new edge; auxiliary edges leave their own vertices away from it.
            apex = p[:, 0] - parent[:, L.DIST, 0, None] * wo
            d = p[:, 1:] - apex[:, None]
            d = d / np.maximum(np.linalg.norm(d, axis=-1, keepdims=True), 1e-300)
            same = np.all(p[:, 1:] == p[:, :1], axis=-1)
            d = np.where(same[..., None], wo[:, None], d)
            side_b = np.sign(np.einsum("mc,mc->m", wo, n_b))
            ok = np.sign(np.einsum("mkc,mkc->mk", d, n_a)) == side_b[:, None]
        else:
            lobe, eta = batch.lobe[rows], batch.event_eta[rows]
            d, ok = continue_directions(-dd[:, 0], wo, n_b, lobe, eta, -dd[:, 1:], n_a)
            # Anisotropic microfacets: the half-vector keeps its angle to the transported tangent (S23).
            an = np.nonzero(sc.mat_aniso[np.maximum(parent[:, L.MAT, 0], 0).astype(np.int64)])[0]
            if len(an):
                s = vec(L.S, 3)[an]
                d[an], ok[an] = continue_directions(-dd[an, 0], wo[an], n_b[an], lobe[an], eta[an], -dd[an, 1:],
                                                    n_a[an], s[:, 0], s[:, 1:])
        live &= ok
        tri = np.maximum(parent[:, L.TRI, 1:], 0).astype(np.int64).reshape(-1)
        o = K.spawn_rays(np.ascontiguousarray(p[:, 1:].reshape(-1, 3)), sc.geo.tri_ng[tri],
                         np.ascontiguousarray(d.reshape(-1, 3)), sc.extent)
        return live, o.reshape(d.shape), d

    def _trace(self, f: np.ndarray, ri: np.ndarray, ci: np.ndarray, o: np.ndarray, d: np.ndarray,
               dist0: np.ndarray, d64: np.ndarray | None = None) -> None:
        """Trace auxiliary rays (o, d) (k, 3) (float32 ones are traced as they are; ``d64`` the
        float64 directions then) that start at path length ``dist0`` (k,) and write their
        vertices to frames ``f`` (m, WIDTH, 1 + N), ray q at [ri[q], :, ci[q]]."""
        owner = self.owner
        with Timer(owner.stats, "aux_intersect"):
            hits = owner.tracer.intersect(o, d)
        owner.stats.rays["aux"] += len(o)
        with Timer(owner.stats, "aux_frames"):
            LK.write_aux_hits(f, self.layout.offsets, ri, ci, hits.tri, hits.u, hits.v, hits.t,
                              np.ascontiguousarray(d if d64 is None else d64, np.float64), dist0, owner.scene.geo,
                              owner.scene.mats)


_LUM = np.array(LUM)
_NO_ALBEDO = np.zeros(1)
