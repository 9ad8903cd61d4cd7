"""The lifted image coordinate ``lifted_s`` of theta at any path vertex (S2.2, S2.3).

The fallback hierarchy of S2.3, per vertex:

1. closed form: a vertex seen from the camera is the camera projection of its position; a
   vertex reached from a pinhole camera by delta events only lies on a projection path, whose
   film position is the path's own;
2. the configured local fit (linear MLS by default) from the anchors of the vertex's prefix
   node within the search radius, nearest first by the configured distance, with its own
   fallbacks (kernels.tone_fit: the fit, then linear MLS, barycentric, nearest neighbour);
3. first-edge projection: no compatible anchor, the path's own film position.

Per-path tone state travels in :attr:`~nlnrc_style.integrators.batch.PathState.tone`: (n, 2)
int64, column 0 the prefix node of the vertices so far (-1: none), column 1 one while every
edge of the path was a delta event (the camera edge included).
"""

from __future__ import annotations

import numpy as np

from ..kernels import tone_fit as TF
from ..kernels import tone_invert as TI
from ..kernels import tone_kernels as TK
from .anchors import ROOT, AnchorCache
from .params import CHARTS, DISTANCES, FIT_METHODS, ToneConfig

CLOSED_FORM, FIRST_EDGE = TF.CLOSED_FORM, TF.FIRST_EDGE
METHOD_NAMES = TF.METHOD_NAMES


def initial_state(n: int) -> np.ndarray:
    """Tone state (n, 2) of camera paths: the root prefix node, delta chain intact."""
    out = np.empty((n, 2), np.int64)
    out[:, 0] = ROOT
    out[:, 1] = 1
    return out


class Lifter:
    """Inversion of path vertices to image coordinates from an :class:`AnchorCache`.

    Parameters
    ----------
    scene : the loaded scene (its camera projects depth-0 vertices)
    anchors : the run's anchor cache (traced for this scene's film)
    cfg : the run config's ``tone`` section
    """

    def __init__(self, scene, anchors: AnchorCache, cfg: ToneConfig):
        self.scene = scene
        self.anchors = anchors
        self.cfg = cfg
        self.radius_px = cfg.radius_px(scene.width)
        self.method = FIT_METHODS.index(cfg.method)
        self.metric = DISTANCES.index(cfg.distance)
        self.chart = CHARTS.index(cfg.chart)
        self.pinhole = scene.camera.aperture_radius <= 0.0
        #: Vertices inverted by each method (code -> count) and extrapolations, for reports.
        self.counts = np.zeros(len(METHOD_NAMES), np.int64)
        self.extrapolated = 0

    def walk(self, tone: np.ndarray, rows: np.ndarray, shape: np.ndarray, edge_delta: np.ndarray) -> None:
        """Advance the tone state of paths ``rows`` (m,) that reached vertices on ``shape`` (m,)
        along edges that were delta events where ``edge_delta`` (m,) bool."""
        node = tone[rows, 0].copy()
        TK.walk_prefix(node, shape, np.ones(len(rows), bool), self.anchors.child, self.anchors.child.shape[1])
        tone[rows, 0] = node
        tone[rows, 1] &= edge_delta.astype(np.int64)

    def lift(self, p: np.ndarray, wo: np.ndarray, prev: np.ndarray, normal: np.ndarray, tone: np.ndarray,
             pixel: np.ndarray, depth) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Image coordinates of m vertices.

        p : (m, 3) positions ; wo : (m, 3) unit directions towards the previous vertex ; prev :
        (m, 3) the previous vertex (the ray origin) ; normal : (m, 3) shading normals ; tone :
        (m, 2) their tone state (this vertex walked) ; pixel : (m, 2) the path's film position in
        pixels ; depth : int or (m,) vertex depth. Returns (s (m, 2) pixels, method code (m,) int8
        (kernels.tone_fit codes), extrapolated (m,) bool)."""
        m = len(p)
        s = np.array(pixel, dtype=np.float64, copy=True)
        used = np.full(m, FIRST_EDGE, np.int8)
        ext = np.zeros(m, bool)
        depth = np.broadcast_to(np.asarray(depth), (m,))
        seen = (depth == 0) & self.cfg.closed_form
        if seen.any():
            s[seen] = self.scene.camera.project(p[seen])
            used[seen] = CLOSED_FORM
        chain = ~seen & (tone[:, 1] == 1) & (self.pinhole and self.cfg.closed_form)
        used[chain] = CLOSED_FORM
        q = np.nonzero(~seen & ~chain)[0]
        if len(q):
            a = self.anchors
            k = self.cfg.candidates
            plane_n = np.ascontiguousarray(wo[q] if self.chart == 0 else normal[q])
            x, xp = np.ascontiguousarray(p[q]), np.ascontiguousarray(prev[q])
            s0 = np.ascontiguousarray(s[q])
            sq, uq, eq = s0.copy(), np.empty(len(q), np.int8), np.empty(len(q), bool)
            # search and fit in one compiled pass; rows without candidates keep their pixel
            TI.invert_batch(np.ascontiguousarray(tone[q, 0]), x, xp, plane_n, s0, self.radius_px, k, self.metric,
                            self.method, a.pos, a.prev, a.s, a.node_start, a.node_count, a.tree_base, a.tree_leaves,
                            a.tree, sq, uq, eq)
            s[q], used[q], ext[q] = sq, uq, eq
        self.counts += np.bincount(used, minlength=len(self.counts))
        self.extrapolated += int(ext.sum())
        return s, used, ext

    def report(self) -> dict:
        """Vertices inverted per method and the extrapolation count, for the run report."""
        return {"methods": {METHOD_NAMES[i]: int(c) for i, c in enumerate(self.counts) if c},
                "extrapolated": self.extrapolated, "anchors": self.anchors.summary()}
