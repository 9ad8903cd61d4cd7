"""Anchor search of image-space tone (S2.3): the per-prefix-node hierarchy and candidate selection.

The anchors of one prefix node (projection-path vertices that followed the same sequence of
shapes) are sorted by the Morton code of their image coordinate, so each node is a 2D
image-space hash made hierarchical: a balanced binary tree over the sorted anchors whose leaves
hold ``leaf_size`` anchors and whose nodes carry the bounding sphere of their anchors' positions
(3D) and the box of their image coordinates (2D). A query walks the tree best first: the image
box prunes candidates farther than the search radius from the query path's own pixel, the
sphere bounds the candidate distance from below.

Tree nodes of prefix node ``n`` are rows ``tree_base[n] + h`` for heap indices h = 1 .. 2 L - 1
(children 2h, 2h + 1; leaves h = L + j hold the anchors ``start + j cnt // L`` to
``start + (j + 1) cnt // L``), L = ``tree_leaves[n]`` a power of two.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT

ANGULAR, MINIMUM, PLANE = 0, 1, 2
_STACK = 128


def morton_order(s: np.ndarray, cell: float) -> np.ndarray:
    """Morton (Z-order) key (n,) uint64 of image coordinates ``s`` (n, 2) pixels quantised to
    ``cell`` pixels (16 bits per axis)."""
    q = np.clip(np.floor(s / cell), 0, 65535).astype(np.uint64)

    def spread(v):
        v = (v | (v << np.uint64(8))) & np.uint64(0x00FF00FF)
        v = (v | (v << np.uint64(4))) & np.uint64(0x0F0F0F0F)
        v = (v | (v << np.uint64(2))) & np.uint64(0x33333333)
        return (v | (v << np.uint64(1))) & np.uint64(0x55555555)

    return spread(q[:, 0]) | (spread(q[:, 1]) << np.uint64(1))


@nb.njit(**JIT)
def _fit_sphere(pos, s, lo, hi, h, center, radius, smin, smax):
    """Bounding sphere (centroid, max distance) and image box of the anchors lo:hi into row h."""
    cx = cy = cz = 0.0
    smin[h, 0] = smin[h, 1] = np.inf
    smax[h, 0] = smax[h, 1] = -np.inf
    for i in range(lo, hi):
        cx += pos[i, 0]
        cy += pos[i, 1]
        cz += pos[i, 2]
        for a in range(2):
            smin[h, a] = min(smin[h, a], s[i, a])
            smax[h, a] = max(smax[h, a], s[i, a])
    k = hi - lo
    cx, cy, cz = cx / k, cy / k, cz / k
    r = 0.0
    for i in range(lo, hi):
        r = max(r, (pos[i, 0] - cx) ** 2 + (pos[i, 1] - cy) ** 2 + (pos[i, 2] - cz) ** 2)
    center[h, 0], center[h, 1], center[h, 2] = cx, cy, cz
    radius[h] = math.sqrt(r)


@nb.njit(**JIT)
def build_trees(pos, s, node_start, node_count, tree_base, tree_leaves, center, radius, smin, smax):
    """Fill the bounding spheres (center (T, 3), radius (T,); -1 = empty) and image boxes
    (smin, smax (T, 2)) of every prefix node's tree (layout in the module docstring). Every tree
    node's sphere is fitted to its own anchors (tighter than merging its children's)."""
    for n in range(len(node_start)):
        cnt, st, L, b = node_count[n], node_start[n], tree_leaves[n], tree_base[n]
        if cnt == 0:
            continue
        level = L
        while level >= 1:
            for j in range(level):
                # heap index level + j covers leaves j * (L / level) .. (j + 1) * (L / level)
                span = L // level
                lo, hi = st + (j * span) * cnt // L, st + ((j + 1) * span) * cnt // L
                h = b + level + j
                if hi <= lo:
                    radius[h] = -1.0
                else:
                    _fit_sphere(pos, s, lo, hi, h, center, radius, smin, smax)
            level //= 2


@nb.njit(**JIT)
def _box_far(smin, smax, h, sx, sy, r2):
    """True when the image box of tree node h is farther than sqrt(r2) from (sx, sy)."""
    dx = max(smin[h, 0] - sx, 0.0, sx - smax[h, 0])
    dy = max(smin[h, 1] - sy, 0.0, sy - smax[h, 1])
    return dx * dx + dy * dy > r2


@nb.njit(**JIT)
def _bound(metric, center, radius, h, x, u, xp):
    """Lower bound of the traversal key from query x to any anchor under tree node h: for
    ANGULAR the key is 1 - cos of the angle at xp from direction u (monotone in d_L, no acos),
    else the Euclidean distance from x."""
    cx, cy, cz, r = center[h, 0], center[h, 1], center[h, 2], radius[h]
    if metric == ANGULAR:
        vx, vy, vz = cx - xp[0], cy - xp[1], cz - xp[2]
        dc = math.sqrt(vx * vx + vy * vy + vz * vz)
        if dc <= r:
            return 0.0
        c = min(1.0, max(-1.0, (u[0] * vx + u[1] * vy + u[2] * vz) / dc))
        sb = r / dc  # sin of the sphere's angular radius
        cb = math.sqrt(max(0.0, 1.0 - sb * sb))
        if c >= cb:  # the direction u points into the sphere's cone
            return 0.0
        sc = math.sqrt(max(0.0, 1.0 - c * c))
        return 1.0 - (c * cb + sc * sb)  # 1 - cos(theta_c - beta)
    d = math.sqrt((cx - x[0]) ** 2 + (cy - x[1]) ** 2 + (cz - x[2]) ** 2)
    return max(0.0, d - r)


@nb.njit(**JIT)
def _anchor_distance(metric, pos, i, x, u, xp):
    """The traversal key of anchor i (see :func:`_bound`)."""
    if metric == ANGULAR:
        vx, vy, vz = pos[i, 0] - xp[0], pos[i, 1] - xp[1], pos[i, 2] - xp[2]
        dv = math.sqrt(vx * vx + vy * vy + vz * vz)
        if dv <= 0.0:
            return 2.0
        return 1.0 - min(1.0, max(-1.0, (u[0] * vx + u[1] * vy + u[2] * vz) / dv))
    return math.sqrt((pos[i, 0] - x[0]) ** 2 + (pos[i, 1] - x[1]) ** 2 + (pos[i, 2] - x[2]) ** 2)


@nb.njit(**JIT)
def _insert(best_d, best_i, cnt, kmax, d, i):
    """Insert (d, i) into the ascending top-k list; returns the new count."""
    if cnt == kmax and d >= best_d[kmax - 1]:
        return cnt
    j = cnt if cnt < kmax else kmax - 1
    while j > 0 and best_d[j - 1] > d:
        best_d[j] = best_d[j - 1]
        best_i[j] = best_i[j - 1]
        j -= 1
    best_d[j] = d
    best_i[j] = i
    return cnt + 1 if cnt < kmax else cnt


@nb.njit(**JIT)
def _nearest(metric, kmax, x, u, xp, sx, sy, r2, pos, s, st, cnt, b, L, center, radius, smin, smax,
             best_d, best_i):
    """Nearest-child-first walk of one prefix node's tree (exact: a subtree is skipped only when
    its bound is no better than the k-th best); fills best_d/best_i ascending, returns the count.

    A leaf budget (stopping after a few leaves) was measured and rejected: on the spherical
    mirror of tests/test_tone_lift.py, 16 leaves made 73 % of the fits extrapolate and the median
    error 0.65 px instead of 0.02 px."""
    stack = np.empty(_STACK, np.int64)
    sb = np.empty(_STACK)
    top = 0
    stack[0] = 1
    sb[0] = 0.0
    top = 1
    found = 0
    while top > 0:
        top -= 1
        hh = stack[top]
        if found == kmax and sb[top] >= best_d[kmax - 1]:
            continue
        if hh >= L:
            j = hh - L
            lo, hi = st + j * cnt // L, st + (j + 1) * cnt // L
            for i in range(lo, hi):
                dsx, dsy = s[i, 0] - sx, s[i, 1] - sy
                if dsx * dsx + dsy * dsy > r2:
                    continue
                found = _insert(best_d, best_i, found, kmax, _anchor_distance(metric, pos, i, x, u, xp), i)
            continue
        c1, c2 = 2 * hh, 2 * hh + 1
        b1 = np.inf if radius[b + c1] < 0.0 or _box_far(smin, smax, b + c1, sx, sy, r2) else \
            _bound(metric, center, radius, b + c1, x, u, xp)
        b2 = np.inf if radius[b + c2] < 0.0 or _box_far(smin, smax, b + c2, sx, sy, r2) else \
            _bound(metric, center, radius, b + c2, x, u, xp)
        # push the farther first so the nearer is popped next
        if b1 > b2:
            c1, c2, b1, b2 = c2, c1, b2, b1
        if b2 < np.inf and top < _STACK:
            stack[top], sb[top] = c2, b2
            top += 1
        if b1 < np.inf and top < _STACK:
            stack[top], sb[top] = c1, b1
            top += 1
    return found


@nb.njit(parallel=True, **JIT)
def select_candidates(q_node, x, xp, nrm, s0, r_px, kmax, metric, pos, prev, s, node_start, node_count, tree_base,
                      tree_leaves, center, radius, smin, smax, out_idx, out_count):
    """The ``kmax`` nearest anchors of each query among those of its prefix node whose image
    coordinate lies within ``r_px`` pixels of the query path's pixel.

    q_node : (n,) prefix node (-1: none) ; x, xp : (n, 3) query vertex and previous vertex ;
    nrm : (n, 3) chart normal (plane distance) ; s0 : (n, 2) the query path's pixel ;
    metric : ANGULAR (d_L, the angle at xp), MINIMUM (d_m, distance from x to the candidate's
    incoming ray) or PLANE (d_P, distance from x to where that ray meets the chart plane); the
    last two rank the 4 kmax anchors nearest in 3D. out_idx : (n, kmax) anchor rows, nearest
    first ; out_count : (n,) how many were found."""
    r2 = r_px * r_px
    for q in nb.prange(len(q_node)):
        out_count[q] = 0
        n = q_node[q]
        if n < 0 or n >= len(node_start) or node_count[n] == 0:
            continue
        ux, uy, uz = x[q, 0] - xp[q, 0], x[q, 1] - xp[q, 1], x[q, 2] - xp[q, 2]
        lu = math.sqrt(ux * ux + uy * uy + uz * uz)
        u = np.empty(3)
        if lu > 0.0:
            u[0], u[1], u[2] = ux / lu, uy / lu, uz / lu
        else:
            u[0], u[1], u[2] = 0.0, 0.0, 1.0
        k2 = kmax if metric == ANGULAR else min(4 * kmax, 256)
        best_d = np.empty(k2)
        best_i = np.empty(k2, np.int64)
        found = _nearest(metric, k2, x[q], u, xp[q], s0[q, 0], s0[q, 1], r2, pos, s, node_start[n], node_count[n],
                         tree_base[n], tree_leaves[n], center, radius, smin, smax, best_d, best_i)
        if metric != ANGULAR and found > 0:
            # re-rank the 3D-nearest by the asked distance
            fd = np.empty(found)
            for j in range(found):
                i = best_i[j]
                wx, wy, wz = pos[i, 0] - prev[i, 0], pos[i, 1] - prev[i, 1], pos[i, 2] - prev[i, 2]
                ax, ay, az = x[q, 0] - prev[i, 0], x[q, 1] - prev[i, 1], x[q, 2] - prev[i, 2]
                lw2 = wx * wx + wy * wy + wz * wz
                if lw2 <= 0.0:
                    fd[j] = np.inf
                elif metric == MINIMUM:
                    cx, cy, cz = ay * wz - az * wy, az * wx - ax * wz, ax * wy - ay * wx
                    fd[j] = math.sqrt((cx * cx + cy * cy + cz * cz) / lw2)
                else:
                    den = nrm[q, 0] * wx + nrm[q, 1] * wy + nrm[q, 2] * wz
                    if abs(den) < 1e-12 * math.sqrt(lw2):
                        fd[j] = np.inf
                    else:
                        t = (nrm[q, 0] * ax + nrm[q, 1] * ay + nrm[q, 2] * az) / den
                        fd[j] = math.sqrt((prev[i, 0] + t * wx - x[q, 0]) ** 2 + (prev[i, 1] + t * wy - x[q, 1]) ** 2
                                          + (prev[i, 2] + t * wz - x[q, 2]) ** 2)
            order = np.argsort(fd)
            m = min(kmax, found)
            for j in range(m):
                out_idx[q, j] = best_i[order[j]]
            out_count[q] = m
        else:
            for j in range(found):
                out_idx[q, j] = best_i[j]
            out_count[q] = found


@nb.njit(**JIT)
def walk_prefix(node, shape, hit, child, n_shapes):
    """Advance prefix nodes ``node`` (n,) in place by the shapes ``shape`` (n,) of the hit rows
    (``hit`` (n,) bool): node <- child[node, shape] (-1, no such prefix, stays -1)."""
    for i in range(len(node)):
        if not hit[i]:
            continue
        n = node[i]
        sh = shape[i]
        node[i] = child[n, sh] if n >= 0 and 0 <= sh < n_shapes else -1
