"""The anchor prepass of image-space tone (S2.3) in compiled stages: one vertex of every
projection path per call, the prefix tree grown as the paths go, and the per-node reordering.

Projection paths treat every surface as a perfect mirror and add the refraction branch on
transmissive ones (tone.anchors). A step takes the closest hits of one depth and writes, for
each hit, its anchor record and its continuation rays (mirror, then refraction unless totally
internally reflected). Prefix nodes are numbered as they are met: a hash table maps
(parent node, shape) to the child's id.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT
from .path_kernels import _spawn, surface

#: Row flags of :func:`project_hits`.
MISS, MIRROR, BOTH = 0, 1, 2


@nb.njit(parallel=True, **JIT)
def project_hits(tri, b1, b2, d, geo, transmissive, mat_eta, refract, extent, p, ro, rd, to, td, flag):
    """Geometry of one depth of projection paths, row by row.

    tri (m,) global triangle or -1, b1, b2 (m,) barycentrics, d (m, 3) unit ray directions ;
    transmissive (M,) bool (materials with a refraction branch), mat_eta (M,) int/ext index ;
    refract : follow the refraction branch at all. Writes the hit point p (m, 3), the spawned
    mirror ray (ro, rd) and refraction ray (to, td) (m, 3) and flag (m,) int8: MISS, MIRROR (no
    refraction ray) or BOTH. Same normals, spawn and refraction as the path tracer's kernels."""
    tri_p, tri_n, tri_shape, tri_sphere, tri_flat = geo.tri_p, geo.tri_n, geo.tri_shape, geo.tri_sphere, geo.tri_flat
    shape_center, shape_radius, shape_flip = geo.shape_center, geo.shape_radius, geo.shape_flip
    shape_material, tri_emitter, mat_twosided, tri_ng = geo.shape_material, geo.tri_emitter, geo.mat_twosided, \
        geo.tri_ng
    for i in nb.prange(len(tri)):
        f = tri[i]
        if f < 0:
            flag[i] = MISS
            continue
        dx, dy, dz = d[i, 0], d[i, 1], d[i, 2]
        px, py, pz, nx, ny, nz, cos_o, sh, m, e = surface(
            tri_p, tri_n, tri_shape, tri_sphere, tri_flat, shape_center, shape_radius, shape_flip, shape_material,
            tri_emitter, f, b1[i], b2[i], dx, dy, dz)
        if m >= 0 and mat_twosided[m] and cos_o < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        p[i, 0], p[i, 1], p[i, 2] = px, py, pz
        gx, gy, gz = tri_ng[f, 0], tri_ng[f, 1], tri_ng[f, 2]
        dn = dx * nx + dy * ny + dz * nz
        rx, ry, rz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
        rd[i, 0], rd[i, 1], rd[i, 2] = rx, ry, rz
        ro[i, 0], ro[i, 1], ro[i, 2] = _spawn(px, py, pz, gx, gy, gz, rx, ry, rz, extent)
        flag[i] = MIRROR
        if not (refract and m >= 0 and transmissive[m]):
            continue
        c = -dn
        eta = mat_eta[m]
        ratio, sx, sy, sz = 1.0 / eta, nx, ny, nz
        if c <= 0.0:  # leaving the medium
            ratio, sx, sy, sz = eta, -nx, -ny, -nz
        c = abs(c)
        k = 1.0 - ratio * ratio * (1.0 - c * c)
        if k <= 0.0:  # total internal reflection: the mirror branch only
            continue
        a = ratio * c - math.sqrt(k)
        tx, ty, tz = ratio * dx + a * sx, ratio * dy + a * sy, ratio * dz + a * sz
        ln = math.sqrt(tx * tx + ty * ty + tz * tz)
        tx, ty, tz = tx / ln, ty / ln, tz / ln
        td[i, 0], td[i, 1], td[i, 2] = tx, ty, tz
        to[i, 0], to[i, 1], to[i, 2] = _spawn(px, py, pz, gx, gy, gz, tx, ty, tz, extent)
        flag[i] = BOTH


@nb.njit(inline="always", **JIT)
def _hash(key):
    """Multiplicative hash of a non-negative int64 key (wrapping product, high bits folded in)."""
    h = key * 0x5851F42D4C957F2D
    return h ^ (h >> 29)


@nb.njit(inline="always", **JIT)
def _child(tab_key, tab_val, key, n_nodes, node_parent, node_shape, node_depth, parent, shape, depth):
    """Id of the prefix node ``key`` = parent * n_shapes + shape, added (id n_nodes[0]) when new."""
    mask = len(tab_key) - 1
    h = _hash(key) & mask
    while True:
        k = tab_key[h]
        if k == key:
            return tab_val[h]
        if k < 0:
            c = n_nodes[0]
            tab_key[h], tab_val[h] = key, c
            node_parent[c], node_shape[c], node_depth[c] = parent, shape, depth
            n_nodes[0] = c + 1
            return c
        h = (h + 1) & mask


@nb.njit(**JIT)
def rehash(tab_key, tab_val, new_key, new_val):
    """Move the entries of one prefix hash table into a larger empty one (keys -1)."""
    mask = len(new_key) - 1
    for j in range(len(tab_key)):
        key = tab_key[j]
        if key < 0:
            continue
        h = _hash(key) & mask
        while new_key[h] >= 0:
            h = (h + 1) & mask
        new_key[h], new_val[h] = key, tab_val[j]


@nb.njit(**JIT)
def record_step(flag, tri, tri_shape, o, s, node, p, ro, rd, to, td, depth, n_shapes, more, keep, tab_key,
                tab_val, n_nodes, node_parent, node_shape, node_depth, rec_pos, rec_prev, rec_s, rec_node, nxt_o,
                nxt_d, nxt_s, nxt_node):
    """Compact one depth: the anchor records of the hit rows on shapes with ``keep`` (S,) bool
    (rec_* (<= h, ...), h hits: position, previous vertex ``o``, film position, prefix node) and,
    when ``more``, the continuation rays of every hit (nxt_* (<= 2 h, ...)). Prefix nodes are
    found or added in the hash table (capacity at least twice the nodes after this step).
    Returns (anchors recorded, continuation rays)."""
    nh = 0
    nn = 0
    for i in range(len(flag)):
        if flag[i] == MISS:
            continue
        sh = tri_shape[tri[i]]
        c = _child(tab_key, tab_val, node[i] * n_shapes + sh, n_nodes, node_parent, node_shape, node_depth, node[i],
                   sh, depth)
        if keep[sh]:
            for a in range(3):
                rec_pos[nh, a] = p[i, a]
                rec_prev[nh, a] = o[i, a]
            rec_s[nh, 0], rec_s[nh, 1] = s[i, 0], s[i, 1]
            rec_node[nh] = c
            nh += 1
        if not more:
            continue
        nn = _continue(nn, i, c, ro, rd, s, nxt_o, nxt_d, nxt_s, nxt_node)
        if flag[i] == BOTH:
            nn = _continue(nn, i, c, to, td, s, nxt_o, nxt_d, nxt_s, nxt_node)
    return nh, nn


@nb.njit(inline="always", **JIT)
def _continue(nn, i, c, o, d, s, nxt_o, nxt_d, nxt_s, nxt_node):
    """Write row i's continuation ray (o, d) with its film position and prefix node c as row nn
    of the next depth; returns nn + 1."""
    for a in range(3):
        nxt_o[nn, a] = o[i, a]
        nxt_d[nn, a] = d[i, a]
    nxt_s[nn, 0], nxt_s[nn, 1] = s[i, 0], s[i, 1]
    nxt_node[nn] = c
    return nn + 1


@nb.njit(**JIT)
def group_by_node(node, count, start):
    """Counting sort: rows (A,) int64 of the anchors grouped by prefix node (stable), with the
    per-node counts and starts (N,) filled in."""
    count[:] = 0
    for i in range(len(node)):
        count[node[i]] += 1
    acc = 0
    for n in range(len(count)):
        start[n] = acc
        acc += count[n]
    fill = start.copy()
    out = np.empty(len(node), np.int64)
    for i in range(len(node)):
        out[fill[node[i]]] = i
        fill[node[i]] += 1
    return out


@nb.njit(parallel=True, **JIT)
def gather_anchors(order, pos, prev, s, depth, pos_o, prev_o, s_o, depth_o):
    """Rows ``order`` of the anchor arrays into the output arrays (row j <- order[j])."""
    for j in nb.prange(len(order)):
        i = order[j]
        for a in range(3):
            pos_o[j, a] = pos[i, a]
            prev_o[j, a] = prev[i, a]
        s_o[j, 0], s_o[j, 1] = s[i, 0], s[i, 1]
        depth_o[j] = depth[i]
