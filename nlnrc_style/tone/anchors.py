"""The anchor prepass of image-space tone (S2.3) and the prefix tree that stores it.

A *projection path* starts at a film position s through the pinhole (the lens centre) and
treats every surface as a perfect mirror, adding the refraction branch on transmissive ones: its
k-th vertex is phi_k(s), the anchor map. Every vertex becomes an anchor (x, s, prefix): its
position, the film position it came from (pixels) and the sequence of shapes hit so far, the
node of a prefix tree (node 0 = the camera). A real path's vertex is inverted from the anchors of
the node its own shape sequence leads to (:class:`~.lift.Lifter`).
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import numpy as np

from ..kernels import anchor_kernels as AK
from ..kernels import bsdf_kernels as BK
from ..kernels import tone_kernels as TK
from .params import ToneConfig

ROOT = 0


@dataclass
class AnchorCache:
    """Anchors sorted by prefix node, then in kd order of their positions (kernels.tone_kernels).

    pos, prev : (A, 3) anchor position and the previous vertex of its projection path (the
    camera for depth 0) ; s : (A, 2) film position in pixels ; depth : (A,) int ;
    node_start, node_count : (N,) the anchors of prefix node n are rows
    ``node_start[n] : node_start[n] + node_count[n]`` ; node_depth : (N,) ; child : (N, n_shapes)
    int64 child node (-1: no projection path took that shape next) ; tree_base, tree_leaves
    (N,) and the node table tree (T, 8): the per-node image-space hierarchy
    (kernels.tone_kernels) ; width, height : the film it was traced for ; seconds : prepass wall
    time ; rays : rays traced."""

    pos: np.ndarray
    prev: np.ndarray
    s: np.ndarray
    depth: np.ndarray
    node_start: np.ndarray
    node_count: np.ndarray
    node_depth: np.ndarray
    child: np.ndarray
    tree_base: np.ndarray
    tree_leaves: np.ndarray
    tree: np.ndarray
    width: int
    height: int
    seconds: float
    rays: int

    def __len__(self) -> int:
        return len(self.pos)

    @property
    def n_nodes(self) -> int:
        return len(self.node_start)

    def summary(self) -> dict:
        """Sizes for reports: anchors, prefix nodes, anchors per depth, prepass seconds."""
        return {"anchors": len(self), "prefix_nodes": self.n_nodes, "rays": self.rays,
                "per_depth": np.bincount(self.depth).tolist() if len(self) else [], "seconds": round(self.seconds, 3)}


#: Rays per tracing task in the prepass: a depth's rays are in film order and cost unevenly
#: (sky in one part of the image, glass in another), so the pool gets several tasks per thread.
_TRACE_CHUNK = 8192


def film_positions(width: int, height: int, per_pixel: int) -> np.ndarray:
    """Stratified film positions (width * height * per_pixel, 2) in pixels: per_pixel = g^2 takes
    the centres of a g x g grid in each pixel, other counts a rank-1 lattice (deterministic)."""
    g = int(round(per_pixel ** 0.5))
    j = np.arange(per_pixel)
    if g * g == per_pixel:
        off = np.stack([(j % g + 0.5) / g, (j // g + 0.5) / g], axis=-1)
    else:
        off = np.stack([(j + 0.5) / per_pixel, np.mod(0.5 + j * 0.6180339887498949, 1.0)], axis=-1)
    return AK.film_grid(width, height, off)


def build_anchors(scene, tracer, cfg: ToneConfig, seed: int = 0, keep: np.ndarray | None = None) -> AnchorCache:
    """Trace the projection paths of every pixel and build the prefix tree (``seed`` unused:
    the film positions are a fixed stratification, so every render of a run shares one cache).
    ``keep`` (S,) bool: store only the anchors on these shapes (None: all); the paths still go
    through every shape, so the prefix tree is the same.

    Per depth, chunk by chunk in the thread that traced it (the tracer's ``closest_chunks``):
    the hits' projection vertices, their prefix nodes (new ones numbered as met, chunks in row
    order), then the compacted anchor records and continuation rays (kernels.anchor_kernels).
    A chunk's rows stay in the core's caches from its trace to its output: the prepass is bound
    by memory traffic more than by arithmetic."""
    del seed
    t0 = time.perf_counter()
    sc, cam = scene, scene.camera
    W, H = sc.width, sc.height
    s = film_positions(W, H, cfg.anchors_per_pixel)
    x0, y0, x1, y1 = cfg.anchor_region
    if (x0, y0, x1, y1) != (0.0, 0.0, 1.0, 1.0):
        s = s[(s[:, 0] >= x0 * W) & (s[:, 0] < x1 * W) & (s[:, 1] >= y0 * H) & (s[:, 1] < y1 * H)]
    o, d, o32, d32, tmax = AK.lens_centre_rays(s, W, H, cam.tan_x, cam.tan_y, cam.R, cam.origin, cam.near_clip,
                                               cam.far_clip, cam.kernel_aperture, cam.focus_distance)
    node = np.full(len(s), ROOT, np.int64)
    w = np.ones(len(s))
    n_shapes = max(len(sc.shapes), 1)
    # The BSDF's own code (a bump or normal map does not change which way a path goes) and the mask.
    code = np.asarray(sc.mat_code) & ~BK.PERTURBED
    transmissive = np.isin(code, (BK.DIELECTRIC, BK.ROUGHDIELECTRIC, BK.THINDIELECTRIC)) | (code >= BK.MASKED)
    mat_eta = np.array(sc.mat_prm[:, 0], dtype=np.float64) if len(code) else np.ones(1)
    if len(code):
        # a thin sheet and a mask's null interaction: straight through
        mat_eta[(code == BK.THINDIELECTRIC) | (code >= BK.MASKED)] = 1.0
        # a principled BSDF with transmission: its eta sits in slot 5
        pr = (code == BK.PRINCIPLED) & (sc.mat_prm[:, 16] > 0.0)  # a masked one passes straight through
        transmissive |= pr
        mat_eta[pr] = sc.mat_prm[pr, 5]
        # a blend: transmissive through a nested dielectric, with its eta
        for m in np.nonzero(code % BK.MASKED == BK.BLEND)[0]:
            kids = [int(sc.mat_prm[m, 2]), int(sc.mat_prm[m, 4])]
            through = [c for c in kids if transmissive[c]]
            transmissive[m] = transmissive[m] or bool(through)
            mat_eta[m] = 1.0 if code[m] >= BK.MASKED or not through else mat_eta[through[0]]
    # Where a real path picks reflection or refraction by the Fresnel reflectance, the two branches
    # share the projection path's weight (F, 1 - F): a plain (rough) dielectric, not masked.
    fresnel_split = np.isin(code, (BK.DIELECTRIC, BK.ROUGHDIELECTRIC))
    if not len(transmissive):
        transmissive = fresnel_split = np.zeros(1, bool)
    keep_shape = np.ones(n_shapes, bool) if keep is None else np.ascontiguousarray(keep, bool)
    if len(keep_shape) != n_shapes:
        raise ValueError(f"keep has {len(keep_shape)} entries, the scene {n_shapes} shapes")
    tri_shape = sc.geo.tri_shape
    tree = _PrefixTable(1024)
    recs = []
    rays = 0
    for depth in range(cfg.max_depth):
        if not len(o):
            break
        step = _DepthStep(o, d, s, node, w, depth + 1 < cfg.max_depth)

        def number(a, b, st=step, depth=depth):
            # Prefix nodes of rows a .. b (one chunk at a time, in row order), then their outputs.
            tree.reserve(b - a)
            nk, nn = AK.chunk_nodes(a, b, st.tri, tri_shape, st.node, st.w, st.buf, st.both, cfg.min_branch_weight,
                                    depth, n_shapes, st.more, keep_shape, tree.key, tree.val, tree.count, tree.parent,
                                    tree.shape, tree.depth, st.child)
            r0, n0 = st.at
            st.at = (r0 + nk, n0 + nn)
            AK.chunk_write(a, b, r0, n0, st.tri, tri_shape, st.o, st.s, st.w, st.buf, st.both, st.child,
                           cfg.min_branch_weight, st.more, keep_shape, *st.rec, *st.nxt)

        def stage(k, a, b, geom, prim, u, v, st=step):
            # In the thread that traced rows a .. b: their projection vertices; then this chunk and
            # the ready ones after it are numbered and written, unless an earlier one is pending
            # (whoever numbers that one goes on with this one: no thread waits).
            AK.chunk_vertices(a, geom, prim, u, v, tracer.tri_offset, st.d, sc.geo, transmissive, mat_eta,
                              fresnel_split, cfg.refraction, sc.extent, st.tri, st.buf, st.both)
            st.run_ready(k, (a, b), number)

        tracer.closest_chunks(o32, d32, tmax, stage, chunk=_TRACE_CHUNK)
        step.check()
        rays += len(o)
        nk, nn = step.at
        recs.append(tuple(x[:nk] for x in step.rec) + (np.full(nk, depth, np.int64),))
        o, d, s, node, w, o32, d32 = (x[:nn] for x in step.nxt)
        tmax = None
    n_nodes = int(tree.count[0])
    child = np.full((n_nodes, n_shapes), -1, np.int64)
    kids = np.arange(1, n_nodes)
    child[tree.parent[kids], tree.shape[kids]] = kids
    if recs:
        pos, prev, s, rec_node, depth = (np.concatenate(c) for c in zip(*recs, strict=True))
    else:
        pos = prev = np.zeros((0, 3))
        s = np.zeros((0, 2))
        rec_node = depth = np.zeros(0, np.int64)
    return _assemble(pos, prev, s, rec_node, depth, child, tree.depth[:n_nodes].copy(), cfg, W, H,
                     time.perf_counter() - t0, rays)


class _DepthStep:
    """One depth of projection paths while its chunks go through the tracing pool: the rays
    o, d (m, 3), film positions s (m, 2), prefix nodes node (m,) and weights w (m,); per-row
    scratch (triangle, projection vertex, both branches, child node); the anchor records and
    continuation rays (room for every row and both branches of every row); and which chunks
    wait to have their prefix nodes numbered (one chunk at a time, in row order)."""

    def __init__(self, o, d, s, node, w, more):
        m = len(o)
        self.o, self.d, self.s, self.node, self.w, self.more = o, d, s, node, w, more
        self.tri = np.empty(m, np.int64)
        self.buf = np.empty((m, 17))
        self.both = np.zeros(m, bool)
        self.child = np.empty(m, np.int64)
        self.rec = (np.empty((m, 3)), np.empty((m, 3)), np.empty((m, 2)), np.empty(m, np.int64))
        nr = 2 * m if more else 0
        self.nxt = (np.empty((nr, 3)), np.empty((nr, 3)), np.empty((nr, 2)), np.empty(nr, np.int64), np.empty(nr),
                    np.empty((nr, 3), np.float32), np.empty((nr, 3), np.float32))
        self.at = (0, 0)  # records and rays written so far
        self._ready = {}  # chunk -> its rows, vertices done, not yet numbered
        self._next = 0  # the next chunk to number
        self._busy = False  # a thread is numbering
        self._error = None
        self._lock = threading.Lock()

    def run_ready(self, k: int, rows, number) -> None:
        """Chunk k (rows = (a, b)) has its vertices: number(a, b) it and every ready chunk
        after it in order, unless a chunk before it is still pending or another thread is
        numbering (that thread takes it). After a failure no further chunk is numbered."""
        with self._lock:
            self._ready[k] = rows
            if self._busy or self._next != k or self._error is not None:
                return
            self._busy = True
        while True:
            try:
                number(*rows)
            except BaseException as e:
                with self._lock:
                    self._error, self._busy = e, False
                raise
            with self._lock:
                del self._ready[self._next]
                self._next += 1
                rows = self._ready.get(self._next)
                if rows is None:
                    self._busy = False
                    return

    def check(self) -> None:
        """After the depth's chunks: raise what failed; every chunk must have been numbered."""
        if self._error is not None:
            raise self._error
        if self._ready:
            raise RuntimeError(f"anchor prepass: chunks {sorted(self._ready)} were never numbered")


class _PrefixTable:
    """The prefix tree while the prepass grows it: a hash table (parent, shape) -> node and the
    nodes' parent, shape and depth; node 0 (the camera) exists from the start."""

    def __init__(self, cap: int):
        self.count = np.ones(1, np.int64)
        self.key = np.full(cap, -1, np.int64)
        self.val = np.zeros(cap, np.int64)
        self.parent = np.full(cap, -1, np.int64)
        self.shape = np.full(cap, -1, np.int64)
        self.depth = np.full(cap, -1, np.int64)

    def reserve(self, more: int) -> None:
        """Room for ``more`` new nodes with the table at most half full."""
        need = 2 * (int(self.count[0]) + more)
        if need <= len(self.key):
            return
        cap = 1 << int(need - 1).bit_length()
        key, val = np.full(cap, -1, np.int64), np.zeros(cap, np.int64)
        AK.rehash(self.key, self.val, key, val)
        self.key, self.val = key, val
        for name in ("parent", "shape", "depth"):
            old = getattr(self, name)
            new = np.full(cap, -1, np.int64)
            new[:len(old)] = old
            setattr(self, name, new)


def _assemble(pos, prev, s, node, depth, child, node_depth, cfg, W, H, seconds, rays) -> AnchorCache:
    """Sort anchors (A, ...) of prefix nodes ``node`` (A,) into their nodes, kd order inside each,
    and build the trees. child (N, n_shapes), node_depth (N,) describe the prefix tree."""
    n_nodes = len(node_depth)
    count = np.zeros(n_nodes, np.int64)
    start = np.zeros(n_nodes, np.int64)
    order = AK.group_by_node(np.ascontiguousarray(node, np.int64), count, start)
    # L = the largest power of two <= count / leaf_size: leaves hold leaf_size to 2 leaf_size anchors.
    per = np.maximum(1, count // cfg.leaf_size)
    if cfg.closed_form:
        # Vertices seen from the camera invert in closed form (tone.lift), so no query searches
        # the nodes of depth 0: one leaf each, no kd order (their anchors stay, unsearched).
        per[np.asarray(node_depth) == 0] = 1
    leaves = (1 << np.floor(np.log2(per)).astype(np.int64)).astype(np.int64)
    pos, prev, s = (np.ascontiguousarray(a, np.float64) for a in (pos, prev, s))
    nodes = TK.balanced_nodes(count)
    TK.kd_order(pos, start, count, leaves, order, nodes)
    A = len(order)
    out = (np.empty((A, 3)), np.empty((A, 3)), np.empty((A, 2)), np.empty(A, np.int64))
    AK.gather_anchors(order, pos, prev, s, np.ascontiguousarray(depth, np.int64), *out)
    pos, prev, s, depth = out
    base = np.concatenate([[0], np.cumsum(2 * leaves)[:-1]]).astype(np.int64)
    T = int(2 * leaves.sum())
    tree = TK.node_table(T)
    TK.build_trees(pos, s, start, count, base, leaves, tree, nodes)
    return AnchorCache(pos, prev, s, depth, start, count, np.asarray(node_depth, np.int64), child, base, leaves,
                       tree, W, H, seconds, rays)
