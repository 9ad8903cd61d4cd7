"""The anchor prepass of image-space tone (S2.3) in compiled stages: one vertex of every
projection path per call, the prefix tree grown as the paths go, and the per-node reordering.

Projection paths treat every surface as a perfect mirror and add the refraction branch on
transmissive ones (tone.anchors). One depth runs in three stages per chunk of rays, each chunk in
the thread that traced it: the hits' projection vertices (:func:`chunk_vertices`), their prefix
nodes (:func:`chunk_nodes`, one chunk at a time in row order), and the anchor records and
continuation rays (mirror, then refraction unless totally internally reflected;
:func:`chunk_write`) at the offsets the second stage counted. Prefix nodes are numbered as they
are met: a hash table maps (parent node, shape) to the child's id.

The chunk stages run in the tracer's pool threads, each with one numba thread; their loops sit
in a one-iteration ``prange``, as in path_kernels.shade: numba compiles the body as a separate
(gufunc) function, which runs these loops about 2x faster than a plain njit loop does.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT
from .bsdf_kernels import fresnel_dielectric
from .path_kernels import _spawn, camera_ray_at, store_camera_ray, surface


@nb.njit(parallel=True, **JIT)
def film_grid(width, height, off):
    """Film positions (width * height * k, 2) in pixels: each pixel's corner plus the k offsets
    off (k, 2), pixels in row order."""
    k = off.shape[0]
    out = np.empty((width * height * k, 2))
    for p in nb.prange(width * height):
        x, y = float(p % width), float(p // width)
        for j in range(k):
            out[p * k + j, 0] = x + off[j, 0]
            out[p * k + j, 1] = y + off[j, 1]
    return out


@nb.njit(parallel=True, **JIT)
def lens_centre_rays(s, width, height, tan_x, tan_y, R, origin, near_clip, far_clip, aperture, focus):
    """The rays of projection paths: through film positions s (n, 2) in pixels and the lens
    centre (the camera kernels' :func:`~.path_kernels.camera_ray_at` with a zero lens sample;
    ``aperture`` < 0 orthographic). Returns o, d (n, 3) float64, their float32 copies and tmax
    (n,) float32."""
    n = s.shape[0]
    o = np.empty((n, 3))
    d = np.empty((n, 3))
    o32 = np.empty((n, 3), np.float32)
    d32 = np.empty((n, 3), np.float32)
    tmax = np.empty(n, np.float32)
    for i in nb.prange(n):
        px, py, pz, wx, wy, wz, z, near_t = camera_ray_at(0, s[i, 0], s[i, 1], 0.0, 0.0, 0.0, 0.0, width, height,
                                                          tan_x, tan_y, R, origin, near_clip, aperture, focus)
        store_camera_ray(i, px, py, pz, wx, wy, wz, z, near_t, far_clip, o, d, o32, d32, tmax)
    return o, d, o32, d32, tmax


@nb.njit(inline="always", **JIT)
def _project_into(buf, both, j, f, b1, b2, dx, dy, dz, tri_p, tri_n, tri_shape, tri_sphere, tri_flat, shape_center,
                  shape_radius, shape_flip, shape_material, tri_emitter, mat_twosided, tri_ng, transmissive, mat_eta,
                  fresnel_split, refract, extent):
    """The projection-path vertex of a ray with unit direction d hitting triangle f at
    barycentrics (b1, b2) (arrays of the ``geo`` bundle), into row j of the scratch block: the
    hit point buf[j, 0:3], the spawned mirror ray (origin 3:6, direction 6:9) and, on a
    transmissive material (``refract``) unless totally internally reflected, the spawned
    refraction ray (origin 9:12, direction 12:15) with both[j] True. buf[j, 15] and buf[j, 16]
    are the mirror and refraction branches' shares of the path's weight: the dielectric Fresnel
    reflectance F and 1 - F on materials with ``fresnel_split`` (M,), else 1 and 1 (each branch
    keeps the whole weight; the mirror branch alone at total internal reflection). Same normals,
    spawn and refraction as the path tracer's kernels."""
    px, py, pz, nx, ny, nz, cos_o, sh, m, e = surface(
        tri_p, tri_n, tri_shape, tri_sphere, tri_flat, shape_center, shape_radius, shape_flip, shape_material,
        tri_emitter, f, b1, b2, dx, dy, dz)
    if m >= 0 and mat_twosided[m] and cos_o < 0.0:
        nx, ny, nz = -nx, -ny, -nz
    buf[j, 0], buf[j, 1], buf[j, 2] = px, py, pz
    gx, gy, gz = tri_ng[f, 0], tri_ng[f, 1], tri_ng[f, 2]
    dn = dx * nx + dy * ny + dz * nz
    rx, ry, rz = dx - 2.0 * dn * nx, dy - 2.0 * dn * ny, dz - 2.0 * dn * nz
    buf[j, 6], buf[j, 7], buf[j, 8] = rx, ry, rz
    buf[j, 3], buf[j, 4], buf[j, 5] = _spawn(px, py, pz, gx, gy, gz, rx, ry, rz, extent)
    both[j] = False
    buf[j, 15] = buf[j, 16] = 1.0
    if not (refract and m >= 0 and transmissive[m]):
        return
    c = -dn
    eta = mat_eta[m]
    ratio, sx, sy, sz = 1.0 / eta, nx, ny, nz
    if c <= 0.0:  # leaving the medium
        ratio, sx, sy, sz = eta, -nx, -ny, -nz
    c = abs(c)
    k = 1.0 - ratio * ratio * (1.0 - c * c)
    if k <= 0.0:  # total internal reflection: the mirror branch only
        return
    if fresnel_split[m]:
        fr = fresnel_dielectric(-dn, eta)[0]
        buf[j, 15], buf[j, 16] = fr, 1.0 - fr
    a = ratio * c - math.sqrt(k)
    tx, ty, tz = ratio * dx + a * sx, ratio * dy + a * sy, ratio * dz + a * sz
    ln = math.sqrt(tx * tx + ty * ty + tz * tz)
    tx, ty, tz = tx / ln, ty / ln, tz / ln
    buf[j, 12], buf[j, 13], buf[j, 14] = tx, ty, tz
    buf[j, 9], buf[j, 10], buf[j, 11] = _spawn(px, py, pz, gx, gy, gz, tx, ty, tz, extent)
    both[j] = True


@nb.njit(inline="always", **JIT)
def _hash(key):
    """Multiplicative hash of a non-negative int64 key (wrapping product, high bits folded in)."""
    h = key * 0x5851F42D4C957F2D
    return h ^ (h >> 29)


@nb.njit(inline="always", **JIT)
def _slot(tab_key, key):
    """Slot of ``key`` in the table (linear probing): where it is, or the empty slot (key -1)
    where it would go."""
    mask = len(tab_key) - 1
    h = _hash(key) & mask
    while tab_key[h] != key and tab_key[h] >= 0:
        h = (h + 1) & mask
    return h


@nb.njit(inline="always", **JIT)
def _child(tab_key, tab_val, key, n_nodes, node_parent, node_shape, node_depth, parent, shape, depth):
    """Id of the prefix node ``key`` = parent * n_shapes + shape, added (id n_nodes[0]) when new."""
    h = _slot(tab_key, key)
    if tab_key[h] == key:
        return tab_val[h]
    c = n_nodes[0]
    tab_key[h], tab_val[h] = key, c
    node_parent[c], node_shape[c], node_depth[c] = parent, shape, depth
    n_nodes[0] = c + 1
    return c


@nb.njit(**JIT)
def rehash(tab_key, tab_val, new_key, new_val):
    """Move the entries of one prefix hash table into a larger empty one (keys -1)."""
    for j in range(len(tab_key)):
        key = tab_key[j]
        if key >= 0:
            h = _slot(new_key, key)  # keys are distinct: the empty slot where it goes
            new_key[h], new_val[h] = key, tab_val[j]


@nb.njit(parallel=True, **JIT)
def chunk_vertices(a, geom, prim, u, v, tri_offset, d, geo, transmissive, mat_eta, fresnel_split, refract, extent,
                   tri, buf, both):
    """The first stage of one depth of projection paths, for the rows ``a .. a + len(geom)``
    that one tracing task took: Embree's per-geometry ids geom, prim (-1: a miss) and float32
    barycentrics u, v of those rays (directions d (m, 3), all rows) to the global triangle
    tri[i] (-1: a miss) and the projection vertex of each hit into buf[i] and both[i]
    (:func:`_project_into`); transmissive, mat_eta, fresnel_split (M,) as it takes them."""
    tri_p, tri_n, tri_shape, tri_sphere, tri_flat = geo.tri_p, geo.tri_n, geo.tri_shape, geo.tri_sphere, geo.tri_flat
    shape_center, shape_radius, shape_flip = geo.shape_center, geo.shape_radius, geo.shape_flip
    shape_material, tri_emitter, mat_twosided, tri_ng = geo.shape_material, geo.tri_emitter, geo.mat_twosided, \
        geo.tri_ng
    for _ in nb.prange(1):  # one iteration: see the module docstring
        for j in range(len(geom)):
            i = a + j
            g = geom[j]
            if g < 0:
                tri[i] = -1
                continue
            f = tri_offset[g] + prim[j]
            tri[i] = f
            _project_into(buf, both, i, f, np.float64(u[j]), np.float64(v[j]), d[i, 0], d[i, 1], d[i, 2], tri_p,
                          tri_n, tri_shape, tri_sphere, tri_flat, shape_center, shape_radius, shape_flip,
                          shape_material, tri_emitter, mat_twosided, tri_ng, transmissive, mat_eta, fresnel_split,
                          refract, extent)


@nb.njit(parallel=True, **JIT)
def chunk_nodes(a, b, tri, tri_shape, node, w, buf, both, min_weight, depth, n_shapes, more, keep, tab_key, tab_val,
                n_nodes, node_parent, node_shape, node_depth, child):
    """The second stage, for rows a .. b, run for one chunk at a time in row order: each hit's
    prefix node found or added in the hash table (capacity at least twice the nodes after this
    chunk) into child[i], new nodes numbered in row order. Returns the chunk's (anchor records,
    continuation rays): hits on shapes with ``keep`` (S,) and the branches that keep at least
    ``min_weight`` of the path weight w (when ``more``)."""
    out = np.zeros(2, np.int64)
    for _ in nb.prange(1):  # one iteration: see the module docstring
        nh = 0
        nn = 0
        for i in range(a, b):
            f = tri[i]
            if f < 0:
                continue
            sh = tri_shape[f]
            child[i] = _child(tab_key, tab_val, node[i] * n_shapes + sh, n_nodes, node_parent, node_shape,
                              node_depth, node[i], sh, depth)
            if keep[sh]:
                nh += 1
            if more:
                go_m, go_t = _branches(w[i], buf[i, 15], buf[i, 16], both[i], min_weight)
                nn += go_m + go_t
        out[0], out[1] = nh, nn
    return out[0], out[1]


@nb.njit(parallel=True, **JIT)
def chunk_write(a, b, nh, nn, tri, tri_shape, o, s, w, buf, both, child, min_weight, more, keep, rec_pos, rec_prev,
                rec_s, rec_node, nxt_o, nxt_d, nxt_s, nxt_node, nxt_w, nxt_o32, nxt_d32):
    """The third stage, for rows a .. b: their anchor records from row nh of rec_* on (position,
    previous vertex o, film position s, prefix node) and, when ``more``, their continuation rays
    from row nn of nxt_* on (mirror, then refraction, with weights nxt_w and the float32 copies
    the tracer takes), in row order at the offsets :func:`chunk_nodes`' counts give."""
    for _ in nb.prange(1):  # one iteration: see the module docstring
        r = nh
        q = nn
        for i in range(a, b):
            f = tri[i]
            if f < 0:
                continue
            c = child[i]
            if keep[tri_shape[f]]:
                rec_pos[r, 0], rec_pos[r, 1], rec_pos[r, 2] = buf[i, 0], buf[i, 1], buf[i, 2]
                rec_prev[r, 0], rec_prev[r, 1], rec_prev[r, 2] = o[i, 0], o[i, 1], o[i, 2]
                rec_s[r, 0], rec_s[r, 1] = s[i, 0], s[i, 1]
                rec_node[r] = c
                r += 1
            if not more:
                continue
            go_m, go_t = _branches(w[i], buf[i, 15], buf[i, 16], both[i], min_weight)
            if go_m:
                nxt_w[q] = w[i] * buf[i, 15]
                q = _continue(q, i, c, buf, i, 3, s, nxt_o, nxt_d, nxt_s, nxt_node, nxt_o32, nxt_d32)
            if go_t:
                nxt_w[q] = w[i] * buf[i, 16]
                q = _continue(q, i, c, buf, i, 9, s, nxt_o, nxt_d, nxt_s, nxt_node, nxt_o32, nxt_d32)


@nb.njit(inline="always", **JIT)
def _branches(w, share_m, share_t, both, min_weight):
    """Whether a hit with path weight w continues along its mirror branch (share ``share_m`` of
    w) and its refraction branch (when ``both``; share ``share_t``): each that keeps at least
    ``min_weight``. Returns (mirror, refraction) as 0 / 1 ints."""
    go_m = 1 if w * share_m >= min_weight else 0
    go_t = 1 if both and w * share_t >= min_weight else 0
    return go_m, go_t


@nb.njit(inline="always", **JIT)
def _continue(nn, i, c, buf, j, k, s, nxt_o, nxt_d, nxt_s, nxt_node, nxt_o32, nxt_d32):
    """Write row i's continuation ray (origin buf[j, k:k + 3], direction buf[j, k + 3:k + 6],
    and their float32 copies) with its film position and prefix node c as row nn of the next
    depth; returns nn + 1."""
    for a in range(3):
        nxt_o[nn, a] = nxt_o32[nn, a] = buf[j, k + a]
        nxt_d[nn, a] = nxt_d32[nn, a] = buf[j, k + 3 + a]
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
