"""Compiled kernels of feature lines: the pair metrics and the pair search over auxiliary frames.

A frame block is field-major: ``data`` (m, WIDTH, 1 + n_aux) with the fields of a
:class:`nlnrc_style.lines.layout.Layout` (candidate 0 is the base path). Every kernel takes the
layout's ``offsets`` ``fo`` (13,): the row of each field, indexed by the F_* codes below (-1: the
frame does not hold it; writers skip it). The metric codes are :data:`METRIC_CODES`; the maths is
described in :mod:`nlnrc_style.lines.metrics`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from ..lines.layout import Layout
from . import JIT
from .path_kernels import _spawn, camera_ray_at, camera_sample, child_key, offset_scale, shading_basis, surface
from .rng_kernels import uniform
from .texture_kernels import LUM, hit_uv, textured_albedo

# Field codes: positions in lines.layout.FIELDS (and in a layout's offsets).
F_VALID, F_HIT, F_OFF, F_P, F_N, F_D, F_SHAPE, F_MAT, F_DIST, F_TRI, F_S, F_EVENTS, F_LIT, F_ALB = range(14)
#: The rows of the full frame (synthetic frames of tests and estimates).
FULL = Layout.OFFSETS
#: A stencil that holds every offset (``search``'s stencil arguments), for synthetic frames.
EVERYWHERE = (0, math.inf, math.inf, np.zeros(1), np.zeros(1))
METRIC_CODES = {"depth": 0, "normal": 1, "shape": 2, "material": 3, "hit": 4, "albedo": 5, "radiance": 6,
                "shadow": 7}
#: A normal pair whose cosine exceeds cos(min_difference) by this much is closer than the
#: minimum angle for certain (the comparison skips its arc cosine).
_COS_MARGIN = 1e-12


@nb.njit(**JIT)
def cos_of_degrees(a):
    """(T,) cos of angles ``a`` (T,) in degrees (the normal metric's early exit)."""
    out = np.empty(a.shape[0])
    for t in range(a.shape[0]):
        out[t] = math.cos(math.radians(a[t]))
    return out


@nb.njit(inline="always", **JIT)
def fires(f, fo, ja, jb, metric, pixel_angle, threshold, min_diff, cos_min, emit_lum):
    """True where candidates ja, jb of frame ``f`` (WIDTH, 1 + n_aux) of layout ``fo`` straddle a
    line (``cos_min``: cos(min_diff) for the normal metric)."""
    if metric == 7:
        # Shadow lines: one candidate lit, the other not (-1: not a candidate of the light edge).
        la, lb = f[fo[F_LIT], ja], f[fo[F_LIT], jb]
        return la >= 0.0 and lb >= 0.0 and la != lb
    ha = f[fo[F_HIT], ja] > 0.0
    hb = f[fo[F_HIT], jb] > 0.0
    if ha != hb:
        return True
    if not ha or metric == 4:
        return False
    if metric == 2:
        return f[fo[F_SHAPE], ja] != f[fo[F_SHAPE], jb]
    if metric == 3:
        return f[fo[F_MAT], ja] != f[fo[F_MAT], jb]
    o = fo[F_OFF]
    dx = f[o, ja] - f[o, jb]
    dy = f[o + 1, ja] - f[o + 1, jb]
    dpx = max(math.sqrt(dx * dx + dy * dy), 1e-9)
    if metric == 0:
        n, dd, di = fo[F_N], fo[F_D], fo[F_DIST]
        da, db = f[di, ja], f[di, jb]
        ca = abs(f[n, ja] * f[dd, ja] + f[n + 1, ja] * f[dd + 1, ja] + f[n + 2, ja] * f[dd + 2, ja])
        cb = abs(f[n, jb] * f[dd, jb] + f[n + 1, jb] * f[dd + 1, jb] + f[n + 2, jb] * f[dd + 2, jb])
        cos = max(max(ca, cb), 0.05)
        diff = abs(da - db)
        return diff > threshold * max(da, db) * pixel_angle * dpx / cos and diff >= min_diff
    if metric == 1:
        n = fo[F_N]
        c = f[n, ja] * f[n, jb] + f[n + 1, ja] * f[n + 1, jb] + f[n + 2, ja] * f[n + 2, jb]
        if c > cos_min + _COS_MARGIN:
            return False  # closer than min_diff: no arc cosine needed
        ang = 0.0 if c >= 1.0 else math.degrees(math.acos(max(c, -1.0)))
        return ang >= threshold * dpx and ang >= min_diff
    if metric == 5:
        a = fo[F_ALB]
        diff = abs(f[a, ja] - f[a, jb])
    else:
        tr = fo[F_TRI]
        diff = abs(emit_lum[int(f[tr, ja])] - emit_lum[int(f[tr, jb])])
    return diff > 0.0 and diff >= threshold * dpx and diff >= min_diff


@nb.njit(parallel=True, **JIT)
def pair_fires(store, fo, refs, ja, jb, metric, pixel_angle, threshold, min_diff, emit_lum):
    """(m, k) bool: does pair (ja[i, q], jb[i, q]) of frame store[refs[i]] (layout ``fo``)
    straddle a line of ``metric``."""
    m, k = ja.shape
    out = np.zeros((m, k), np.bool_)
    cos_min = math.cos(math.radians(min_diff))
    for i in nb.prange(m):
        f = store[refs[i]]
        for q in range(k):
            out[i, q] = fires(f, fo, ja[i, q], jb[i, q], metric, pixel_angle, threshold, min_diff, cos_min,
                              emit_lum)
    return out


@nb.njit(inline="always", **JIT)
def inside(kind, size, bound, prof_r, prof_w, x, y):
    """Is offset (x, y) pixels inside a stencil (lines.stencil's ``table``): kind 0 the disk of
    radius ``size``, 1 the square of half width ``size``, 2 the radial profile of radius ``size``
    (weight >= 0.5 by linear interpolation of the knots, and no further than ``bound``)."""
    if kind == 0:
        return math.sqrt(x * x + y * y) <= size
    if kind == 1:
        return abs(x) <= size and abs(y) <= size
    r = math.sqrt(x * x + y * y)
    rho = r / size
    return rho <= 1.0 and r <= bound and np.interp(rho, prof_r, prof_w) >= 0.5


@nb.njit(parallel=True, **JIT)
def stencil_inside(x, y, kind, size, bound, prof_r, prof_w):
    """:func:`inside` over arrays of offsets (n,) (tests and callers without frames)."""
    out = np.empty(x.shape[0], np.bool_)
    for i in nb.prange(x.shape[0]):
        out[i] = inside(kind, size, bound, prof_r, prof_w, x[i], y[i])
    return out


@nb.njit(inline="always", **JIT)
def search_row(f, fo, idx, u, i, c0, n_max, n_comp, west, metric, kind, size, bound, prof_r, prof_w, pixel_angle,
               threshold, min_diff, cos_min, emit_lum):
    """The pair search of one line type at one frame ``f`` (WIDTH, 1 + N) of layout ``fo``, with
    the uniforms u[i, c0:c0 + 1 + 2 n_max] (the rounding of ``n_comp``, then a and b of each
    comparison) and ``idx`` (1 + N,) scratch: returns the line's distance (the path length to the
    nearer vertex of the first pair that straddles a line), inf when no pair does."""
    n1 = f.shape[1]
    ov, oo, od = fo[F_VALID], fo[F_OFF], fo[F_DIST]
    idx[0] = 0
    c = 1
    for j in range(1, n1):
        if f[ov, j] > 0.0 and inside(kind, size, bound, prof_r, prof_w, f[oo, j], f[oo + 1, j]):
            idx[c] = j
            c += 1
    if c < 2:
        return np.inf
    whole = math.floor(n_comp)
    n_i = int(whole) + (1 if u[i, c0] < n_comp - whole else 0)
    for q in range(min(n_i, n_max)):
        ua, ub = u[i, c0 + 1 + q], u[i, c0 + 1 + n_max + q]
        if west:
            a = 0
            b = 1 + min(int(ub * (c - 1)), c - 2)
        else:
            a = min(int(ua * c), c - 1)
            b = min(int(ub * (c - 1)), c - 2)
            if b >= a:
                b += 1
        ja, jb = idx[a], idx[b]
        if fires(f, fo, ja, jb, metric, pixel_angle, threshold, min_diff, cos_min, emit_lum):
            return min(f[od, ja], f[od, jb])
    return np.inf


@nb.njit(inline="always", **JIT)
def _chunks(m):
    """How many row chunks a parallel loop over m rows uses (one scratch allocation each: enough
    chunks to balance the threads)."""
    return min(m, 256)


@nb.njit(parallel=True, **JIT)
def search(store, fo, refs, kind, size, bound, prof_r, prof_w, u, n_comp, west, metric, pixel_angle, threshold,
           min_diff, emit_lum):
    """The pair search of one line type at m vertices (LLaT S1.4).

    store[refs] (m, WIDTH, 1 + N) frames of layout ``fo`` ; kind, size, bound, prof_r, prof_w: the
    type's stencil (:func:`inside`) ; u (m, 1 + 2 n_max) uniforms: the rounding of ``n_comp``
    comparisons, then (a, b) per comparison ; ``west``: pairs (base, auxiliary) only (West 2021).
    Candidates: the base and the valid auxiliary paths inside the stencil; the first pair that
    straddles a line ends the search. Returns fired (m,) bool and the line's distance (m,): the
    path length to the nearer vertex of that pair (inf where none fired)."""
    m = refs.shape[0]
    n_max = (u.shape[1] - 1) // 2
    fired = np.zeros(m, np.bool_)
    dist = np.full(m, np.inf)
    cos_min = math.cos(math.radians(min_diff))
    n_ch = _chunks(m)
    for ch in nb.prange(n_ch):
        idx = np.empty(store.shape[2], np.int64)
        for i in range(ch * m // n_ch, (ch + 1) * m // n_ch):
            dist[i] = search_row(store[refs[i]], fo, idx, u, i, 0, n_max, n_comp, west, metric, kind, size, bound,
                                 prof_r, prof_w, pixel_angle, threshold, min_diff, cos_min, emit_lum)
            fired[i] = dist[i] < np.inf
    return fired, dist


@nb.njit(parallel=True, **JIT)
def dictionary(store, fo, refs, u, active, barred, cols, n_max, n_comp, metric, threshold, min_diff, kind, size,
               bound, prof_r, prof_w, prof_n, west, front_to_back, nearer, pixel_angle, emit_lum):
    """A line dictionary of T types at m vertices in one pass over each frame (layout ``fo``): per
    type t (arrays of length T) its uniforms u[:, cols[t]:cols[t] + 1 + 2 n_max[t]], count
    ``n_comp``, metric, threshold, min difference and stencil (profile knots prof_r[t, :prof_n[t]],
    prof_w[t, ...]); a type runs where ``active[t]`` (it detects at this depth) and the frame's
    base events (none where the layout holds no events: the camera vertex) share no bit with
    ``barred[t]``. Front to back the type whose line point is nearest wins (nearer by more than
    ``nearer``, relative, else the earlier type); otherwise the first type that fires. Returns the
    winning type per vertex (m,) (-1: no line)."""
    m = refs.shape[0]
    n_types = active.shape[0]
    winner = np.full(m, -1, np.int64)
    cos_min = cos_of_degrees(min_diff)
    oe = fo[F_EVENTS]
    n_ch = _chunks(m)
    for ch in nb.prange(n_ch):
        idx = np.empty(store.shape[2], np.int64)
        for i in range(ch * m // n_ch, (ch + 1) * m // n_ch):
            f = store[refs[i]]
            events = int(f[oe, 0]) if oe >= 0 else 0
            best = np.inf
            for t in range(n_types):
                if not active[t] or (events & barred[t]) != 0:
                    continue
                k = prof_n[t]
                dist = search_row(f, fo, idx, u, i, cols[t], n_max[t], n_comp[t], west, metric[t], kind[t], size[t],
                                  bound[t], prof_r[t, :k], prof_w[t, :k], pixel_angle, threshold[t], min_diff[t],
                                  cos_min[t], emit_lum)
                if dist == np.inf:
                    continue
                if not front_to_back:
                    winner[i] = t
                    break
                if winner[i] < 0 or dist < best * (1.0 - nearer):
                    winner[i] = t
                    best = dist
    return winner


@nb.njit(parallel=True, **JIT)
def write_aux_hits(out, fo, rows, cols, tri, u, v, t, d, dist0, geo, mats):
    """Write the vertices the auxiliary rays reached into frames ``out`` (m, WIDTH, 1 + N) of
    layout ``fo``: ray q goes to frame rows[q], candidate cols[q] (>= 1); tri, u, v, t (k,) its
    hit (tri -1: a miss), d (k, 3) its direction, dist0 (k,) the path length at its origin. The
    offsets stay as they are; every other field the layout holds is written (the point, the
    shading normal as the kernels' ``surface`` and two-sided flip give it, its tangent as
    ``shading_basis`` gives it, ids, the path length, the luminance of its albedo, textured where
    its material is: ``mats``, kernels.bundles.Materials)."""
    tri_p, tri_n, tri_shape, tri_sphere, tri_flat = geo.tri_p, geo.tri_n, geo.tri_shape, geo.tri_sphere, geo.tri_flat
    mat_albedo, mat_prm, tex = mats.albedo, mats.prm, mats.tex
    mat_tex, tex_bind, tex_meta, tex_data = tex.mat_tex, tex.bind, tex.meta, tex.data
    tri_uv, uv_kind, to_object = tex.tri_uv, tex.uv_kind, tex.to_object
    oa = fo[F_ALB]
    shape_center, shape_radius, shape_flip = geo.shape_center, geo.shape_radius, geo.shape_flip
    shape_material, tri_emitter, mat_twosided = geo.shape_material, geo.tri_emitter, geo.mat_twosided
    tri_dpdu, shape_frame, shape_frame_origin = geo.tri_dpdu, geo.shape_frame, geo.shape_frame_origin
    shape_frame_axis, mat_aniso = geo.shape_frame_axis, geo.mat_aniso
    ov, oh, op, on, od, osh, om, odi, ot, os_ = (fo[F_VALID], fo[F_HIT], fo[F_P], fo[F_N], fo[F_D], fo[F_SHAPE],
                                                 fo[F_MAT], fo[F_DIST], fo[F_TRI], fo[F_S])
    for q in nb.prange(tri.shape[0]):
        i, j = rows[q], cols[q]
        f = tri[q]
        out[i, ov, j] = 1.0
        if od >= 0:
            for c in range(3):
                out[i, od + c, j] = d[q, c]
        if f < 0:
            out[i, oh, j] = 0.0
            for o in (op, on, os_):
                if o >= 0:
                    for c in range(3):
                        out[i, o + c, j] = 0.0
            for o in (osh, om, ot, oa):
                if o >= 0:
                    out[i, o, j] = -1.0
            out[i, odi, j] = np.inf
            continue
        px, py, pz, nx, ny, nz, cos_o, sh, m, _ = surface(
            tri_p, tri_n, tri_shape, tri_sphere, tri_flat, shape_center, shape_radius, shape_flip, shape_material,
            tri_emitter, f, u[q], v[q], d[q, 0], d[q, 1], d[q, 2])
        if mat_twosided[m] and cos_o < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        if os_ >= 0:
            s, _ = shading_basis(nx, ny, nz, mat_aniso[m], f, sh, px, py, pz, tri_dpdu, shape_frame,
                                 shape_frame_origin, shape_frame_axis)
            out[i, os_, j], out[i, os_ + 1, j], out[i, os_ + 2, j] = s
        out[i, oh, j] = 1.0
        if op >= 0:
            out[i, op, j], out[i, op + 1, j], out[i, op + 2, j] = px, py, pz
        if on >= 0:
            out[i, on, j], out[i, on + 1, j], out[i, on + 2, j] = nx, ny, nz
        if osh >= 0:
            out[i, osh, j] = sh
        if om >= 0:
            out[i, om, j] = m
        if ot >= 0:
            out[i, ot, j] = f
        if oa >= 0:
            if mat_tex[m, 1] > 0:
                tu, tv = hit_uv(f, u[q], v[q], px, py, pz, sh, tri_uv, uv_kind, to_object)
                ar, ag, ab = textured_albedo(m, tu, tv, mat_tex, tex_bind, tex_meta, tex_data, mat_albedo, mat_prm)
            else:
                ar, ag, ab = mat_albedo[m, 0], mat_albedo[m, 1], mat_albedo[m, 2]
            out[i, oa, j] = LUM[0] * ar + LUM[1] * ag + LUM[2] * ab
        out[i, odi, j] = dist0[q] + t[q]


# Taylor coefficients of sin and cos (x^(2k+1) / (2k+1)!, x^(2k) / (2k)!) to x^17 and x^18: on
# |x| <= pi / 4 they are within 1e-16 of math.sin / math.cos, and several times faster.
_SIN = tuple((-1.0) ** k / math.factorial(2 * k + 1) for k in range(9))
_COS = tuple((-1.0) ** k / math.factorial(2 * k) for k in range(10))


@nb.njit(inline="always", **JIT)
def _sincos_quarter(x):
    """(sin x, cos x) for |x| <= pi / 4 by polynomials (error below 1e-16)."""
    x2 = x * x
    s = _SIN[8]
    for k in range(7, -1, -1):
        s = s * x2 + _SIN[k]
    c = _COS[9]
    for k in range(8, -1, -1):
        c = c * x2 + _COS[k]
    return s * x, c


@nb.njit(inline="always", **JIT)
def _disk(x, y):
    """The concentric (Shirley-Chiu) map of [0, 1)^2 onto the unit disk (as lines.stencil's)."""
    a, b = 2.0 * x - 1.0, 2.0 * y - 1.0
    if a == 0.0 and b == 0.0:
        return 0.0, 0.0
    if abs(a) > abs(b):
        sn, cs = _sincos_quarter((math.pi / 4.0) * (b / a))
        return a * cs, a * sn
    # phi = pi / 2 - x: cos phi = sin x, sin phi = cos x.
    sn, cs = _sincos_quarter((math.pi / 4.0) * (a / b))
    return b * sn, b * cs


@nb.njit(parallel=True, **JIT)
def first_frames(out, fo, keys, pix, salt, n_aux, radius, rows, cols, width, height, tan_x, tan_y, R, origin,
                 near_clip, aperture, focus, ftab):
    """The auxiliary offsets of the frames (layout ``fo``) of m camera paths' first vertices into
    ``out`` (m, WIDTH, 1 + n_aux), and their camera rays: n_aux stratified offsets in the disk of
    ``radius`` pixels (column 0, the base, at offset 0). Offset j: cell (row, col) = divmod(j,
    cols) of a rows x cols grid, jittered by uniforms 2j, 2j + 1 of the child stream (0, salt) of
    the path key ``keys[i]``, mapped by the concentric disk map (lines.stencil.stratified_disk).
    Ray j of path i (row i * n_aux + j of the returned d, o32 and d32) is the camera ray of key
    ``keys[i]`` through pixel ``pix[i]`` moved by the offset (path_kernels.camera_ray, as the
    base ray: the same lens sample). Returns the directions d (float64, for the vertices) and
    o32, d32 (for Embree); no float64 origin is needed. The camera node holds nothing: all of it
    follows from the key."""
    m = keys.shape[0]
    k = m * n_aux
    d = np.empty((k, 3))
    o32 = np.empty((k, 3), np.float32)
    d32 = np.empty((k, 3), np.float32)
    oo = fo[F_OFF]
    for i in nb.prange(m):
        key = keys[i]
        ka = child_key(key, 0, salt)
        # The camera sample is shared by the base ray and its neighbours.
        jx, jy, lx, ly = camera_sample(key, aperture, ftab, pix[i], width, height)
        out[i, oo, 0] = out[i, oo + 1, 0] = 0.0
        row = col = 0
        for j in range(n_aux):
            dx, dy = _disk((col + uniform(ka, 2 * j)) / cols, (row + uniform(ka, 2 * j + 1)) / rows)
            ox, oy = radius * dx, radius * dy
            out[i, oo, j + 1], out[i, oo + 1, j + 1] = ox, oy
            q = i * n_aux + j
            px, py, pz, wx, wy, wz, _, _ = camera_ray_at(pix[i], jx, jy, lx, ly, ox, oy, width, height, tan_x, tan_y,
                                                         R, origin, near_clip, aperture, focus)
            d[q, 0], d[q, 1], d[q, 2] = wx, wy, wz
            o32[q, 0], o32[q, 1], o32[q, 2] = px, py, pz
            for c in range(3):
                d32[q, c] = d[q, c]
            col += 1  # (row, col) = divmod(j + 1, cols), without dividing
            if col == cols:
                row, col = row + 1, 0
    return d, o32, d32


@nb.njit(parallel=True, **JIT)
def write_base(out, fo, store, parents, first, rows, tri, t, p, frame, d, shape, mat, alb, event):
    """Frames (layout ``fo``) of the vertices ``rows`` of a batch into ``out`` (m, WIDTH, 1 + N):
    the parent nodes' offsets (with ``first``, at the camera: the offsets already in ``out``, path
    length and events 0), the base vertex (interactions tri, t, p, frame, d, shape, mat and albedo
    luminance ``alb`` of the batch; ``alb`` is read only when the layout holds it) in column 0
    with the parent's event mask or'ed with ``event[i]`` (the kind of the event that made row i's
    ray), and the auxiliary columns marked not reached (the caller traces them)."""
    m = rows.shape[0]
    n1 = out.shape[2]
    ov, oh, oo, op, on, od, osh, om, odi, ot, os_, oe = (fo[F_VALID], fo[F_HIT], fo[F_OFF], fo[F_P], fo[F_N], fo[F_D],
                                                         fo[F_SHAPE], fo[F_MAT], fo[F_DIST], fo[F_TRI], fo[F_S],
                                                         fo[F_EVENTS])
    oa = fo[F_ALB]
    for i in nb.prange(m):
        par = store[parents[i]]
        r = rows[i]
        for j in range(n1):
            if not first:
                out[i, oo, j] = par[oo, j]
                out[i, oo + 1, j] = par[oo + 1, j]
            out[i, ov, j] = 0.0
            out[i, oh, j] = 0.0
        out[i, ov, 0] = 1.0
        h = tri[r] >= 0
        out[i, oh, 0] = 1.0 if h else 0.0
        for c in range(3):
            if op >= 0:
                out[i, op + c, 0] = p[r, c] if h else 0.0
            if on >= 0:
                out[i, on + c, 0] = frame[r, 2, c] if h else 0.0
            if os_ >= 0:
                out[i, os_ + c, 0] = frame[r, 0, c] if h else 0.0
            if od >= 0:
                out[i, od + c, 0] = d[r, c]
        if osh >= 0:
            out[i, osh, 0] = shape[r] if h else -1.0
        if om >= 0:
            out[i, om, 0] = mat[r] if h else -1.0
        if ot >= 0:
            out[i, ot, 0] = tri[r] if h else -1.0
        if oa >= 0:
            out[i, oa, 0] = alb[r] if h else -1.0
        d0 = 0.0 if first else par[odi, 0]
        out[i, odi, 0] = d0 + (t[r] if h else np.inf)
        if oe >= 0:
            e0 = 0 if first else int(par[oe, 0])
            out[i, oe, 0] = float(e0 | event[i])


@nb.njit(**JIT)
def light_rays(store, fo, refs, y, sd, stmax, ytri, tri_ng, extent, cos_prune):
    """The light connections of the auxiliary paths (shadow lines, lines.shadows): for m base
    vertices whose light sample reached emitter point ``y[i]`` (or direction ``sd[i]`` when
    ``stmax[i]`` is inf: a light at infinity), from frames store[refs[i]] (layout ``fo``), each
    auxiliary path j that reached a surface of the base's shape, with a shading normal within
    ``cos_prune`` of the base's, connects its own vertex to the same point. A connection that
    leaves on the other side of its surface than the base's (``sd[i]`` against the base normal)
    is not lit and traces nothing.

    Returns rows, cols (k,) of the traced connections, their float32 origins, directions and
    lengths (k, 3), (k, 3), (k,) (shortened at an area light as the base's are), and ``cand``
    (m, 1 + N) bool: the candidates of each vertex (the base, and the auxiliary paths above)."""
    m = refs.shape[0]
    n1 = store.shape[2]
    ov, oh, op, on, osh, ot = fo[F_VALID], fo[F_HIT], fo[F_P], fo[F_N], fo[F_SHAPE], fo[F_TRI]
    cand = np.zeros((m, n1), np.bool_)
    k = 0
    for i in range(m):
        f = store[refs[i]]
        cand[i, 0] = True
        for j in range(1, n1):
            if f[ov, j] > 0.0 and f[oh, j] > 0.0 and f[osh, j] == f[osh, 0]:
                c = f[on, 0] * f[on, j] + f[on + 1, 0] * f[on + 1, j] + f[on + 2, 0] * f[on + 2, j]
                if c >= cos_prune:
                    cand[i, j] = True
                    k += 1
    rows = np.empty(k, np.int64)
    cols = np.empty(k, np.int64)
    o32 = np.empty((k, 3), np.float32)
    d32 = np.empty((k, 3), np.float32)
    t32 = np.empty(k, np.float32)
    q = 0
    for i in range(m):
        f = store[refs[i]]
        side_b = sd[i, 0] * f[on, 0] + sd[i, 1] * f[on + 1, 0] + sd[i, 2] * f[on + 2, 0] >= 0.0
        far = stmax[i] == np.inf
        for j in range(1, n1):
            if not cand[i, j]:
                continue
            px, py, pz = f[op, j], f[op + 1, j], f[op + 2, j]
            if far:
                dx, dy, dz, tmax = sd[i, 0], sd[i, 1], sd[i, 2], np.inf
            else:
                dx, dy, dz = y[i, 0] - px, y[i, 1] - py, y[i, 2] - pz
                dd = math.sqrt(dx * dx + dy * dy + dz * dz)
                if dd <= 0.0:
                    continue
                dx, dy, dz = dx / dd, dy / dd, dz / dd
                tmax = dd
                t = ytri[i]
                if t >= 0:  # an area light: stop short of its surface, as the base's ray does
                    cos_l = abs(dx * tri_ng[t, 0] + dy * tri_ng[t, 1] + dz * tri_ng[t, 2])
                    tmax = dd - (4.0 * offset_scale(y[i, 0], y[i, 1], y[i, 2], extent)
                                 + 2.0 * offset_scale(px, py, pz, extent)) / max(cos_l, 1e-6)
            side_a = dx * f[on, j] + dy * f[on + 1, j] + dz * f[on + 2, j] >= 0.0
            if side_a != side_b or tmax <= 0.0:
                continue  # unlit: the light is behind this surface
            g = int(f[ot, j])
            ox, oy, oz = _spawn(px, py, pz, tri_ng[g, 0], tri_ng[g, 1], tri_ng[g, 2], dx, dy, dz, extent)
            rows[q], cols[q] = i, j
            o32[q, 0], o32[q, 1], o32[q, 2] = ox, oy, oz
            d32[q, 0], d32[q, 1], d32[q, 2] = dx, dy, dz
            t32[q] = tmax
            q += 1
    return rows[:q], cols[:q], o32[:q], d32[:q], t32[:q], cand
