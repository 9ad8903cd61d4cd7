"""The anchor prepass of image-space tone (S2.3) and the prefix tree that stores it.

A *projection path* starts at a film position s through the pinhole (the lens centre) and
treats every surface as a perfect mirror, adding the refraction branch on transmissive ones: its
k-th vertex is phi_k(s), the anchor map. Every vertex becomes an anchor (x, s, prefix): its
position, the film position it came from (pixels) and the sequence of shapes hit so far, the
node of a prefix tree (node 0 = the camera). A real path's vertex is inverted from the anchors of
the node its own shape sequence leads to (:class:`~.lift.Lifter`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from ..kernels import bsdf_kernels as BK
from ..kernels import path_kernels as K
from ..kernels import tone_kernels as TK
from ..tracing import spawn_origin
from .params import ToneConfig

ROOT = 0


@dataclass
class AnchorCache:
    """Anchors sorted by prefix node, then in kd order of their positions (kernels.tone_kernels).

    pos, prev : (A, 3) anchor position and the previous vertex of its projection path (the
    camera for depth 0) ; s : (A, 2) film position in pixels ; depth : (A,) int ;
    node_start, node_count : (N,) the anchors of prefix node n are rows
    ``node_start[n] : node_start[n] + node_count[n]`` ; node_depth : (N,) ; child : (N, n_shapes)
    int64 child node (-1: no projection path took that shape next) ; tree_* : the per-node
    image-space hierarchy (kernels.tone_kernels) ; width, height : the film it was traced for ;
    seconds : prepass wall time ; rays : rays traced."""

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
    center: np.ndarray
    radius: np.ndarray
    smin: np.ndarray
    smax: np.ndarray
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


def film_positions(width: int, height: int, per_pixel: int) -> np.ndarray:
    """Stratified film positions (width * height * per_pixel, 2) in pixels: per_pixel = g^2 takes
    the centres of a g x g grid in each pixel, other counts a rank-1 lattice (deterministic)."""
    g = int(round(per_pixel ** 0.5))
    j = np.arange(per_pixel)
    if g * g == per_pixel:
        off = np.stack([(j % g + 0.5) / g, (j // g + 0.5) / g], axis=-1)
    else:
        off = np.stack([(j + 0.5) / per_pixel, np.mod(0.5 + j * 0.6180339887498949, 1.0)], axis=-1)
    px = np.arange(width * height)
    base = np.stack([px % width, px // width], axis=-1).astype(np.float64)
    return (base[:, None, :] + off[None, :, :]).reshape(-1, 2)


def _mirror(d: np.ndarray, n: np.ndarray) -> np.ndarray:
    return d - 2.0 * np.einsum("ij,ij->i", d, n)[:, None] * n


def _refract(d: np.ndarray, n: np.ndarray, eta: np.ndarray):
    """Refracted unit directions (m, 3) through interfaces with normal n (either side) and
    relative index eta = int/ext, and a mask of the rows without total internal reflection."""
    c = -np.einsum("ij,ij->i", d, n)
    entering = c > 0
    ratio = np.where(entering, 1.0 / eta, eta)
    nn = np.where(entering[:, None], n, -n)
    c = np.abs(c)
    k = 1.0 - ratio * ratio * (1.0 - c * c)
    ok = k > 0
    t = ratio[:, None] * d + (ratio * c - np.sqrt(np.maximum(k, 0.0)))[:, None] * nn
    return t / np.linalg.norm(t, axis=1, keepdims=True), ok


def build_anchors(scene, tracer, cfg: ToneConfig, seed: int = 0) -> AnchorCache:
    """Trace the projection paths of every pixel and build the prefix tree (``seed`` unused:
    the film positions are a fixed stratification, so every render of a run shares one cache)."""
    del seed
    t0 = time.perf_counter()
    sc, cam = scene, scene.camera
    W, H = sc.width, sc.height
    s = film_positions(W, H, cfg.anchors_per_pixel)
    x0, y0, x1, y1 = cfg.anchor_region
    s = s[(s[:, 0] >= x0 * W) & (s[:, 0] < x1 * W) & (s[:, 1] >= y0 * H) & (s[:, 1] < y1 * H)]
    o, d, tmax = cam.generate_rays(s[:, 0] / W, s[:, 1] / H, None)
    node = np.full(len(s), ROOT, np.int64)
    n_shapes = max(len(sc.shapes), 1)
    children: dict[int, int] = {}
    node_depth = [-1]
    recs = []
    rays = 0
    transmissive = np.isin(sc.mat_code, (BK.DIELECTRIC, BK.ROUGHDIELECTRIC)) if cfg.refraction else \
        np.zeros(len(sc.mat_code), bool)
    for depth in range(cfg.max_depth):
        if not len(o):
            break
        hits = tracer.intersect(o, d, tmax)
        rays += len(o)
        ok = np.nonzero(hits.tri >= 0)[0]
        if not len(ok):
            break
        tri, b1, b2 = hits.tri[ok], hits.u[ok], hits.v[ok]
        o, d, s, node = o[ok], d[ok], s[ok], node[ok]
        tp = sc.tri_p[tri]
        p = (1.0 - b1 - b2)[:, None] * tp[:, 0] + b1[:, None] * tp[:, 1] + b2[:, None] * tp[:, 2]
        n = K.shading_normals(tri, b1, b2, np.ascontiguousarray(d), sc.geo)
        shape = sc.tri_shape[tri].astype(np.int64)
        key = node * n_shapes + shape
        uk, inv = np.unique(key, return_inverse=True)
        ids = np.empty(len(uk), np.int64)
        for a, k in enumerate(uk.tolist()):
            if k not in children:
                children[k] = len(node_depth)
                node_depth.append(depth)
            ids[a] = children[k]
        node = ids[inv]
        recs.append((p, o, s, node, np.full(len(p), depth)))
        if depth + 1 == cfg.max_depth:
            break
        ng = sc.tri_ng[tri]
        r = _mirror(d, n)
        nxt_o, nxt_d, nxt_s, nxt_node = [spawn_origin(p, ng, r, sc.extent)], [r], [s], [node]
        mat = sc.shape_material[shape]
        tr = np.nonzero((mat >= 0) & transmissive[np.maximum(mat, 0)])[0]
        if len(tr):
            t, no_tir = _refract(d[tr], n[tr], sc.mat_prm[mat[tr], 0])
            tr, t = tr[no_tir], t[no_tir]
            nxt_o.append(spawn_origin(p[tr], ng[tr], t, sc.extent))
            nxt_d.append(t)
            nxt_s.append(s[tr])
            nxt_node.append(node[tr])
        o, d, s, node = (np.concatenate(a) for a in (nxt_o, nxt_d, nxt_s, nxt_node))
        tmax = None
    return _assemble(recs, children, node_depth, n_shapes, cfg, W, H, time.perf_counter() - t0, rays)


def _assemble(recs, children, node_depth, n_shapes, cfg, W, H, seconds, rays) -> AnchorCache:
    n_nodes = len(node_depth)
    if recs:
        pos, prev, s, node, depth = (np.concatenate(c) for c in zip(*recs, strict=True))
    else:
        pos = prev = np.zeros((0, 3))
        s = np.zeros((0, 2))
        node = depth = np.zeros(0, np.int64)
    order = np.argsort(node, kind="stable")
    count = np.bincount(node, minlength=n_nodes).astype(np.int64)
    start = np.concatenate([[0], np.cumsum(count)[:-1]]).astype(np.int64)
    # L = the largest power of two <= count / leaf_size: leaves hold leaf_size to 2 leaf_size anchors.
    per = np.maximum(1, count // cfg.leaf_size)
    leaves = (1 << np.floor(np.log2(per)).astype(np.int64)).astype(np.int64)
    TK.kd_order(pos, start, count, leaves, order)
    pos, prev, s, node, depth = (np.ascontiguousarray(a[order]) for a in (pos, prev, s, node, depth))
    child = np.full((n_nodes, n_shapes), -1, np.int64)
    for k, c in children.items():
        child[k // n_shapes, k % n_shapes] = c
    base = np.concatenate([[0], np.cumsum(2 * leaves)[:-1]]).astype(np.int64)
    T = int(2 * leaves.sum())
    center, radius = np.zeros((T, 3)), np.full(T, -1.0)
    smin, smax = np.zeros((T, 2)), np.zeros((T, 2))
    TK.build_trees(pos, s, start, count, base, leaves, center, radius, smin, smax)
    return AnchorCache(pos, prev, s, depth, start, count, np.asarray(node_depth, np.int64), child, base, leaves,
                       center, radius, smin, smax, W, H, seconds, rays)
