"""Anchor search of image-space tone (S2.3): the per-prefix-node hierarchy and candidate selection.

The anchors of one prefix node (projection-path vertices that followed the same sequence of
shapes) are put in kd order (:func:`kd_order`: recursive median splits of their positions
along the longest axis), so that a balanced binary tree over the ordered anchors is a 3D
kd-tree whose leaves hold ``leaf_size`` to 2 ``leaf_size`` anchors. Every tree node carries
the bounding sphere of its anchors' positions (3D) and the box of their image coordinates (2D,
the image-space part of the hash). A query walks the tree best first: the image box prunes
candidates farther than the search radius from the query path's own pixel, the sphere bounds
the candidate distance from below. The search is exact, so the order only changes its speed:
on the captured GGX-sweep queries, ordering by the 2D Morton code of s visited 36 leaves per
query (47k queries/s on one core), kd order far fewer (benchmarks/bench_tone_inversion.py).

Tree nodes of prefix node ``n`` are rows ``tree_base[n] + h`` for heap indices h = 1 .. 2 L - 1
(children 2h, 2h + 1; leaves h = L + j hold the anchors ``start + j cnt // L`` to
``start + (j + 1) cnt // L``), L = ``tree_leaves[n]`` a power of two. A row of the node
table ``tree`` (T, 8) is one 64-byte cache line (:func:`node_table` aligns it): the sphere's
centre (columns 0-2) and radius (3; -1 for an empty node), the image box's lower (4, 5) and
upper (6, 7) corner in pixels. The walk reads one line per child (four when the sphere and the
box were four arrays); with the query held in scalars, the GGX sweep's search ran 1.37x faster
than with both as before (benchmarks/bench_tone_inversion.py).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT

ANGULAR, MINIMUM, PLANE = 0, 1, 2
_CHUNK = 64


def balanced_nodes(count: np.ndarray) -> np.ndarray:
    """Prefix nodes (N,) int64 ordered so that the equal contiguous blocks a parallel loop hands
    the kernels' threads get similar work: largest first, dealt out in turn."""
    threads = nb.get_num_threads()
    order = np.argsort(-count, kind="stable")
    return np.ascontiguousarray(np.concatenate([order[k::threads] for k in range(max(threads, 1))]), np.int64)


@nb.njit(**JIT)
def _select(perm, pos, axis, lo, hi, k):
    """Quickselect: reorder ``perm[lo:hi]`` so that the anchors before row k lie no farther
    along ``axis`` than ``perm[k]`` and those after it no nearer (Hoare partition)."""
    left, right = lo, hi - 1
    while left < right:
        a, b, c = pos[perm[left], axis], pos[perm[(left + right) // 2], axis], pos[perm[right], axis]
        pivot = max(min(a, b), min(max(a, b), c))  # median of three
        i, j = left, right
        while i <= j:
            while pos[perm[i], axis] < pivot:
                i += 1
            while pos[perm[j], axis] > pivot:
                j -= 1
            if i <= j:
                perm[i], perm[j] = perm[j], perm[i]
                i += 1
                j -= 1
        if k <= j:
            right = j
        elif k >= i:
            left = i
        else:
            break


@nb.njit(parallel=True, **JIT)
def kd_order(pos, node_start, node_count, tree_leaves, perm, nodes):
    """Reorder the rows ``perm`` (A,) int64 (anchors grouped by prefix node) so that the anchors
    under every heap node of a node's tree (layout in the module docstring) are split at the
    index boundary of its two children by their median along the longest axis of their
    positions ``pos`` (A, 3) (indexed through perm). ``nodes`` : the prefix nodes in the order
    the threads share them out (:func:`balanced_nodes`)."""
    for jn in nb.prange(len(nodes)):
        n = nodes[jn]
        cnt, st, L = node_count[n], node_start[n], tree_leaves[n]
        level = 1
        while level < L:
            span = L // level
            for j in range(level):
                lo, hi = st + (j * span) * cnt // L, st + ((j + 1) * span) * cnt // L
                mid = st + (j * span + span // 2) * cnt // L
                if hi - lo < 2 or mid <= lo or mid >= hi:
                    continue
                x0 = y0 = z0 = np.inf
                x1 = y1 = z1 = -np.inf
                for i in range(lo, hi):
                    r = perm[i]
                    x0, x1 = min(x0, pos[r, 0]), max(x1, pos[r, 0])
                    y0, y1 = min(y0, pos[r, 1]), max(y1, pos[r, 1])
                    z0, z1 = min(z0, pos[r, 2]), max(z1, pos[r, 2])
                ex, ey, ez = x1 - x0, y1 - y0, z1 - z0
                axis = 0 if ex >= ey and ex >= ez else (1 if ey >= ez else 2)
                _select(perm, pos, axis, lo, hi, mid)
            level *= 2


def node_table(T: int) -> np.ndarray:
    """An empty node table (T, 8) float64 whose rows start on 64-byte boundaries (every node
    radius -1)."""
    buf = np.zeros(T * 8 + 8)
    off = (-buf.ctypes.data % 64) // 8
    tree = buf[off:off + T * 8].reshape(T, 8)
    tree[:, 3] = -1.0
    return tree


@nb.njit(**JIT)
def _fit_sphere(pos, s, lo, hi, h, tree):
    """Bounding sphere (centroid, max distance) and image box of the anchors lo:hi into row h."""
    cx = cy = cz = 0.0
    tree[h, 4] = tree[h, 5] = np.inf
    tree[h, 6] = tree[h, 7] = -np.inf
    for i in range(lo, hi):
        cx += pos[i, 0]
        cy += pos[i, 1]
        cz += pos[i, 2]
        for a in range(2):
            tree[h, 4 + a] = min(tree[h, 4 + a], s[i, a])
            tree[h, 6 + a] = max(tree[h, 6 + a], s[i, a])
    k = hi - lo
    cx, cy, cz = cx / k, cy / k, cz / k
    r = 0.0
    for i in range(lo, hi):
        r = max(r, (pos[i, 0] - cx) ** 2 + (pos[i, 1] - cy) ** 2 + (pos[i, 2] - cz) ** 2)
    tree[h, 0], tree[h, 1], tree[h, 2] = cx, cy, cz
    tree[h, 3] = math.sqrt(r)


@nb.njit(parallel=True, **JIT)
def build_trees(pos, s, node_start, node_count, tree_base, tree_leaves, tree, nodes):
    """Fill the node table ``tree`` (T, 8): bounding spheres and image boxes of every prefix
    node's tree (layout in the module docstring; rows of empty nodes get radius -1). Every tree
    node's sphere is fitted to its own anchors (tighter than merging its children's). ``nodes``
    as in :func:`kd_order`."""
    for jn in nb.prange(len(nodes)):
        n = nodes[jn]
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
                    tree[h, 3] = -1.0
                else:
                    _fit_sphere(pos, s, lo, hi, h, tree)
            level //= 2


@nb.njit(inline="always", **JIT)
def _box_far(tree, h, sx, sy, r2):
    """True when the image box of tree node h is farther than sqrt(r2) from (sx, sy)."""
    dx = max(tree[h, 4] - sx, 0.0, sx - tree[h, 6])
    dy = max(tree[h, 5] - sy, 0.0, sy - tree[h, 7])
    return dx * dx + dy * dy > r2


@nb.njit(inline="always", **JIT)
def _bound(metric, tree, h, x0, x1, x2, u0, u1, u2, p0, p1, p2):
    """Lower bound of the traversal key from query x = (x0, x1, x2) to any anchor under tree
    node h: for ANGULAR the key is 1 - cos of the angle at xp = (p0, p1, p2) from the unit
    direction (u0, u1, u2) (monotone in d_L, no acos), else the Euclidean distance from x. The
    query comes in scalars: read from its arrays inside the walk, it cost the walk a third of
    its speed (the loads repeated after every store to the queue and the list)."""
    cx, cy, cz, r = tree[h, 0], tree[h, 1], tree[h, 2], tree[h, 3]
    if metric == ANGULAR:
        # with v = centre - xp, w = u.v, beta the sphere's angular radius (sin beta = r / |v|):
        # cos(theta_c - beta) = (w sqrt(|v|^2 - r^2) + r sqrt(|v|^2 - w^2)) / |v|^2
        vx, vy, vz = cx - p0, cy - p1, cz - p2
        d2 = vx * vx + vy * vy + vz * vz
        r2 = r * r
        if d2 <= r2:
            return 0.0
        w = u0 * vx + u1 * vy + u2 * vz
        t = math.sqrt(d2 - r2)
        if w >= t:  # the direction u points into the sphere's cone
            return 0.0
        return 1.0 - (w * t + r * math.sqrt(max(0.0, d2 - w * w))) / d2
    d = math.sqrt((cx - x0) ** 2 + (cy - x1) ** 2 + (cz - x2) ** 2)
    return max(0.0, d - r)


@nb.njit(inline="always", **JIT)
def _point_distance(pos, i, x0, x1, x2):
    """The traversal key of anchor i for the metrics other than ANGULAR: its distance from x
    (the ANGULAR key, 1 - cos, is computed in the walk's leaf loop)."""
    return math.sqrt((pos[i, 0] - x0) ** 2 + (pos[i, 1] - x1) ** 2 + (pos[i, 2] - x2) ** 2)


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
def _push(hk, hv, size, key, val):
    """Push (key, val) on the binary min-heap hk/hv of ``size`` entries; returns the new size."""
    i = size
    while i > 0:
        parent = (i - 1) // 2
        if hk[parent] <= key:
            break
        hk[i], hv[i] = hk[parent], hv[parent]
        i = parent
    hk[i], hv[i] = key, val
    return size + 1


@nb.njit(**JIT)
def _pop(hk, hv, size):
    """Remove the root of the min-heap (read hk[0], hv[0] before); returns the new size."""
    size -= 1
    key, val = hk[size], hv[size]
    i = 0
    while True:
        c = 2 * i + 1
        if c >= size:
            break
        if c + 1 < size and hk[c + 1] < hk[c]:
            c += 1
        if hk[c] >= key:
            break
        hk[i], hv[i] = hk[c], hv[c]
        i = c
    hk[i], hv[i] = key, val
    return size


@nb.njit(**JIT)
def _nearest(metric, kmax, x, u, xp, sx, sy, r2, pos, s, st, cnt, b, L, tree, best_d, best_i, hk, hv):
    """Best-first walk of one prefix node's tree with a priority queue (hk, hv: scratch of at
    least 2 L entries): tree nodes are opened in the order of their lower bound and the walk
    stops when the next bound is no better than the k-th best, so it opens only the nodes an
    exact search must (half of those a nearest-child-first depth-first walk opened on the
    GGX-sweep queries). Of an opened node's two children the nearer is opened at once when no
    queued node is nearer, so only the other goes through the queue. Fills best_d/best_i
    ascending, returns the count.

    A leaf budget (stopping after a few leaves) was measured and rejected: on the spherical
    mirror of tests/test_tone_lift.py, 16 leaves made 73 % of the fits extrapolate and the median
    error 0.65 px instead of 0.02 px."""
    size = 0
    found = 0
    cur = 1  # the tree node being opened (the root first); -1: take the next from the queue
    x0, x1, x2, u0, u1, u2, p0, p1, p2 = x[0], x[1], x[2], u[0], u[1], u[2], xp[0], xp[1], xp[2]
    while True:
        if cur < 0:
            if size == 0:
                break
            bound, cur = hk[0], hv[0]
            size = _pop(hk, hv, size)
            if found == kmax and bound >= best_d[kmax - 1]:
                break
        hh = cur
        cur = -1
        if hh >= L:
            j = hh - L
            lo, hi = st + j * cnt // L, st + (j + 1) * cnt // L
            if metric != ANGULAR:
                for i in range(lo, hi):
                    dsx, dsy = s[i, 0] - sx, s[i, 1] - sy
                    if dsx * dsx + dsy * dsy <= r2:
                        found = _insert(best_d, best_i, found, kmax, _point_distance(pos, i, x0, x1, x2), i)
                continue
            for i in range(lo, hi):
                vx, vy, vz = pos[i, 0] - p0, pos[i, 1] - p1, pos[i, 2] - p2
                c, l2 = u0 * vx + u1 * vy + u2 * vz, vx * vx + vy * vy + vz * vz
                if found == kmax:
                    # reject without a square root: key < T  <=>  u.v > (1 - T) |v|
                    ct = 1.0 - best_d[kmax - 1]
                    if ct >= 0.0 and (c <= 0.0 or c * c <= ct * ct * l2):
                        continue
                dsx, dsy = s[i, 0] - sx, s[i, 1] - sy
                if dsx * dsx + dsy * dsy > r2:
                    continue
                # the key, 1 - cos of the angle at xp (2: an anchor at xp itself)
                dv = math.sqrt(l2)
                d = 2.0 if dv <= 0.0 else 1.0 - min(1.0, max(-1.0, c / dv))
                found = _insert(best_d, best_i, found, kmax, d, i)
            continue
        # The children's bounds (inf: pruned); the nearer is opened next unless the queue holds
        # a better node, the other is queued: half the queue traffic of queueing both.
        b0 = b1 = np.inf
        h = b + 2 * hh
        if not (tree[h, 3] < 0.0 or _box_far(tree, h, sx, sy, r2)):
            b0 = _bound(metric, tree, h, x0, x1, x2, u0, u1, u2, p0, p1, p2)
        if not (tree[h + 1, 3] < 0.0 or _box_far(tree, h + 1, sx, sy, r2)):
            b1 = _bound(metric, tree, h + 1, x0, x1, x2, u0, u1, u2, p0, p1, p2)
        near, bn, far, bf = 2 * hh, b0, 2 * hh + 1, b1
        if b1 < b0:
            near, bn, far, bf = far, bf, near, bn
        kth = best_d[kmax - 1] if found == kmax else np.inf
        if bf < kth:
            size = _push(hk, hv, size, bf, far)
        if bn < kth:
            if size > 0 and hk[0] < bn:
                size = _push(hk, hv, size, bn, near)
            else:
                cur = near
    return found


@nb.njit(inline="always", **JIT)
def select_one(q, q_node, x, xp, nrm, s0, r2, kmax, k2, metric, pos, prev, s, node_start, node_count, tree_base,
               tree_leaves, tree, best_d, best_i, hk, hv, u, sel):
    """Candidates of query q (arguments as :func:`select_candidates`; r2 the squared radius in
    pixels, k2 the search's list length, best_d / best_i (k2,), hk / hv (2 max leaves + 2) and
    u (3,) scratch): writes the chosen anchor rows into sel[:m], nearest first, returns m."""
    n = q_node[q]
    if n < 0 or n >= len(node_start) or node_count[n] == 0:
        return 0
    ux, uy, uz = x[q, 0] - xp[q, 0], x[q, 1] - xp[q, 1], x[q, 2] - xp[q, 2]
    lu = math.sqrt(ux * ux + uy * uy + uz * uz)
    if lu > 0.0:
        u[0], u[1], u[2] = ux / lu, uy / lu, uz / lu
    else:
        u[0], u[1], u[2] = 0.0, 0.0, 1.0
    found = _nearest(metric, k2, x[q], u, xp[q], s0[q, 0], s0[q, 1], r2, pos, s, node_start[n], node_count[n],
                     tree_base[n], tree_leaves[n], tree, best_d, best_i, hk, hv)
    if metric == ANGULAR or found == 0:
        for j in range(found):
            sel[j] = best_i[j]
        return found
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
                ex, ey = prev[i, 0] + t * wx - x[q, 0], prev[i, 1] + t * wy - x[q, 1]
                ez = prev[i, 2] + t * wz - x[q, 2]
                fd[j] = math.sqrt(ex * ex + ey * ey + ez * ez)
    order = np.argsort(fd)
    m = min(kmax, found)
    for j in range(m):
        sel[j] = best_i[order[j]]
    return m


@nb.njit(inline="always", **JIT)
def search_list_length(kmax, metric):
    """Length of the search's list: kmax for ANGULAR, else the 4 kmax 3D-nearest (at most 256)
    that :func:`select_one` re-ranks."""
    return kmax if metric == ANGULAR else min(4 * kmax, 256)


@nb.njit(inline="always", **JIT)
def queue_capacity(tree_leaves):
    """Entries of the search's priority queue: twice the largest tree's leaves, plus 2."""
    return 2 * (int(tree_leaves.max()) + 1) if len(tree_leaves) else 2


@nb.njit(inline="always", **JIT)
def search_scratch(k2, cap):
    """Per-thread scratch of :func:`select_one`: best_d, best_i (k2,), the queue hk, hv (cap,),
    the direction u (3,) and the chosen rows sel (k2,)."""
    return (np.empty(k2), np.empty(k2, np.int64), np.empty(cap), np.empty(cap, np.int64), np.empty(3),
            np.empty(k2, np.int64))


@nb.njit(parallel=True, **JIT)
def select_candidates(q_node, x, xp, nrm, s0, r_px, kmax, metric, pos, prev, s, node_start, node_count, tree_base,
                      tree_leaves, tree, out_idx, out_count):
    """The ``kmax`` nearest anchors of each query among those of its prefix node whose image
    coordinate lies within ``r_px`` pixels of the query path's pixel.

    q_node : (n,) prefix node (-1: none) ; x, xp : (n, 3) query vertex and previous vertex ;
    nrm : (n, 3) chart normal (plane distance) ; s0 : (n, 2) the query path's pixel ;
    metric : ANGULAR (d_L, the angle at xp), MINIMUM (d_m, distance from x to the candidate's
    incoming ray) or PLANE (d_P, distance from x to where that ray meets the chart plane); the
    last two rank the 4 kmax anchors nearest in 3D. out_idx : (n, kmax) anchor rows, nearest
    first ; out_count : (n,) how many were found."""
    r2 = r_px * r_px
    k2 = search_list_length(kmax, metric)
    cap = queue_capacity(tree_leaves)
    n_chunks = (len(q_node) + _CHUNK - 1) // _CHUNK
    for ch in nb.prange(n_chunks):
        best_d, best_i, hk, hv, u, sel = search_scratch(k2, cap)  # per chunk of queries
        for q in range(ch * _CHUNK, min(len(q_node), (ch + 1) * _CHUNK)):
            m = select_one(q, q_node, x, xp, nrm, s0, r2, kmax, k2, metric, pos, prev, s, node_start, node_count,
                           tree_base, tree_leaves, tree, best_d, best_i, hk, hv, u, sel)
            for j in range(m):
                out_idx[q, j] = sel[j]
            out_count[q] = m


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
