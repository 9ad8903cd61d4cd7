"""Textures in compiled per-ray functions: texture coordinates of a hit, texture lookups, and the
parameter row of a textured material at a hit.

Conventions are Mitsuba 3's (checked against it in ``tests/test_textures.py``):

* Texture coordinates: meshes interpolate their vertices' uv (a mesh file without uv gets the
  barycentric (b1, b2)); an analytic sphere has u = phi / 2 pi, v = theta / pi of the hit in the
  shape's object frame (phi = atan2(y, x) in [0, 2 pi), theta = acos z); a disk has u = r, v =
  phi / 2 pi. ``uv_kind`` (S,) picks the rule (UV_MESH / UV_SPHERE / UV_DISK) and ``to_object``
  (S, 12) holds each shape's world-to-object affine map (rows of a 3 x 4 matrix).
* A bitmap is stored row by row from the image's top, as float32 linear values; u runs along a
  row, v down the rows: texel (x, y) covers [x / W, (x + 1) / W] x [y / H, (y + 1) / H]. Bilinear
  filtering interpolates the texel centres (position uv * size - 1/2); every texel index is
  wrapped by the wrap mode (repeat, mirror, clamp). A one-channel lookup of a colour texture is
  its luminance.
* A checkerboard is ``color0`` where the fractional parts of u and v are both above or both at
  most 1/2, else ``color1``; a one-channel lookup of a checkerboard (a roughness, an opacity)
  swaps the two and takes the colour's mean, as Mitsuba 3.9's ``eval_1`` does (checked against
  it: its renders are the referee).

Tables (built by :mod:`nlnrc_style.scene.textures`):

* ``meta`` (X, META) per texture: kind [0] (TEX_BITMAP / TEX_CHECKER), data offset [1], width [2],
  height [3], channels [4], filter [5] (0 nearest, 1 bilinear), wrap [6] (WRAP_*), the ``to_uv``
  affine map [7:13] (u' = m7 u + m8 v + m9, v' = m10 u + m11 v + m12), color0 [13:16] and
  color1 [16:19] of a checkerboard;
* ``data`` float32: every bitmap's texels, (H, W, C) each, at its offset;
* ``bind`` (B, BIND) the textured parameters: texture [0], first slot of the material's row [1],
  channels written [2] (1 or 3), mode [3] (MODE_*), its constant k [4], and [5] 1 when the value is
  also the material's albedo (the AOV and the cache's input);
* ``mat_tex`` (M, 3): the range [start, start + count) of each material's rows of ``bind``, and
  how many leading slots of its row its BSDF reads (those a textured row copies).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT

UV_MESH, UV_SPHERE, UV_DISK = 0, 1, 2
TEX_BITMAP, TEX_CHECKER = 0, 1
WRAP_REPEAT, WRAP_MIRROR, WRAP_CLAMP = 0, 1, 2
#: How a texture value becomes parameter slots: as it is; times k (a plastic's diffuse divided by
#: 1 - its internal reflectance); x / (1 - k x) (the same with ``nonlinear``).
MODE_DIRECT, MODE_SCALED, MODE_NONLINEAR = 0, 1, 2
META, BIND = 20, 6
INV_TWO_PI = 0.5 / math.pi
INV_PI = 1.0 / math.pi
LUM = (0.212671, 0.715160, 0.072169)  # Mitsuba's luminance weights of linear sRGB


@nb.njit(inline="always", **JIT)
def hit_uv(f, b1, b2, px, py, pz, sh, tri_uv, uv_kind, to_object):
    """Texture coordinates (u, v) of the hit at barycentrics (b1, b2) of triangle f, point p, on
    shape sh (see the module's conventions)."""
    k = uv_kind[sh]
    if k == UV_MESH:
        b0 = 1.0 - b1 - b2
        return (b0 * tri_uv[f, 0, 0] + b1 * tri_uv[f, 1, 0] + b2 * tri_uv[f, 2, 0],
                b0 * tri_uv[f, 0, 1] + b1 * tri_uv[f, 1, 1] + b2 * tri_uv[f, 2, 1])
    a = to_object
    lx = a[sh, 0] * px + a[sh, 1] * py + a[sh, 2] * pz + a[sh, 3]
    ly = a[sh, 4] * px + a[sh, 5] * py + a[sh, 6] * pz + a[sh, 7]
    phi = math.atan2(ly, lx)
    if phi < 0.0:
        phi += 2.0 * math.pi
    if k == UV_DISK:
        return math.sqrt(lx * lx + ly * ly), phi * INV_TWO_PI
    lz = a[sh, 8] * px + a[sh, 9] * py + a[sh, 10] * pz + a[sh, 11]
    ln = math.sqrt(lx * lx + ly * ly + lz * lz)
    c = lz / ln if ln > 0.0 else 1.0
    return phi * INV_TWO_PI, math.acos(min(1.0, max(-1.0, c))) * INV_PI


@nb.njit(inline="always", **JIT)
def _wrap(i, n, mode):
    """Texel index i wrapped into [0, n)."""
    if mode == WRAP_CLAMP:
        return min(max(i, 0), n - 1)
    if mode == WRAP_MIRROR:
        p = i % (2 * n)
        if p < 0:
            p += 2 * n
        return p if p < n else 2 * n - 1 - p
    p = i % n
    return p + n if p < 0 else p


@nb.njit(inline="always", **JIT)
def _texel(data, off, w, nc, x, y, c):
    return np.float64(data[off + (y * w + x) * nc + (c if nc > 1 else 0)])


@nb.njit(**JIT)
def tex_eval(t, u, v, meta, data, one=False):
    """RGB (r, g, b) of texture t at texture coordinates (u, v); ``one``: for a one-channel
    lookup (a checkerboard's colours swap, see the module's conventions)."""
    mu = meta[t, 7] * u + meta[t, 8] * v + meta[t, 9]
    mv = meta[t, 10] * u + meta[t, 11] * v + meta[t, 12]
    if meta[t, 0] == TEX_CHECKER:
        fu = mu - math.floor(mu)
        fv = mv - math.floor(mv)
        o = 13 if ((fu > 0.5) == (fv > 0.5)) != one else 16
        if one:  # Mitsuba's eval_1 of a colour: its mean
            g = (meta[t, o] + meta[t, o + 1] + meta[t, o + 2]) / 3.0
            return g, g, g
        return meta[t, o], meta[t, o + 1], meta[t, o + 2]
    off, w, h, nc = int(meta[t, 1]), int(meta[t, 2]), int(meta[t, 3]), int(meta[t, 4])
    mode = int(meta[t, 6])
    if meta[t, 5] == 0.0:  # nearest
        x = _wrap(int(math.floor(mu * w)), w, mode)
        y = _wrap(int(math.floor(mv * h)), h, mode)
        return _texel(data, off, w, nc, x, y, 0), _texel(data, off, w, nc, x, y, 1), _texel(data, off, w, nc, x, y, 2)
    fx = mu * w - 0.5
    fy = mv * h - 0.5
    x0f = math.floor(fx)
    y0f = math.floor(fy)
    ax = fx - x0f
    ay = fy - y0f
    x0, y0 = int(x0f), int(y0f)
    xa, xb = _wrap(x0, w, mode), _wrap(x0 + 1, w, mode)
    ya, yb = _wrap(y0, h, mode), _wrap(y0 + 1, h, mode)
    w00, w10, w01, w11 = (1.0 - ax) * (1.0 - ay), ax * (1.0 - ay), (1.0 - ax) * ay, ax * ay
    r = (w00 * _texel(data, off, w, nc, xa, ya, 0) + w10 * _texel(data, off, w, nc, xb, ya, 0)
         + w01 * _texel(data, off, w, nc, xa, yb, 0) + w11 * _texel(data, off, w, nc, xb, yb, 0))
    if nc == 1:
        return r, r, r
    g = (w00 * _texel(data, off, w, nc, xa, ya, 1) + w10 * _texel(data, off, w, nc, xb, ya, 1)
         + w01 * _texel(data, off, w, nc, xa, yb, 1) + w11 * _texel(data, off, w, nc, xb, yb, 1))
    b = (w00 * _texel(data, off, w, nc, xa, ya, 2) + w10 * _texel(data, off, w, nc, xb, ya, 2)
         + w01 * _texel(data, off, w, nc, xa, yb, 2) + w11 * _texel(data, off, w, nc, xb, yb, 2))
    return r, g, b


@nb.njit(inline="always", **JIT)
def _slot_value(mode, k, x):
    if mode == MODE_SCALED:
        return k * x
    if mode == MODE_NONLINEAR:
        return x / (1.0 - k * x)
    return x


@nb.njit(**JIT)
def textured_row(m, u, v, mat_prm, dst, r, mat_tex, bind, meta, data, albedo):
    """Write material m's parameter row, with its textures looked up at (u, v), into row r of
    ``dst``; returns its albedo (r, g, b): the textured one where a texture gives it, else
    ``albedo[m]``."""
    for c in range(mat_tex[m, 2]):
        dst[r, c] = mat_prm[m, c]
    ar, ag, ab = albedo[m, 0], albedo[m, 1], albedo[m, 2]
    for q in range(mat_tex[m, 0], mat_tex[m, 0] + mat_tex[m, 1]):
        tr, tg, tb = tex_eval(int(bind[q, 0]), u, v, meta, data, bind[q, 2] == 1.0)
        s = int(bind[q, 1])
        mode = int(bind[q, 3])
        k = bind[q, 4]
        if bind[q, 2] == 1.0:
            dst[r, s] = _slot_value(mode, k, LUM[0] * tr + LUM[1] * tg + LUM[2] * tb)
        else:
            dst[r, s] = _slot_value(mode, k, tr)
            dst[r, s + 1] = _slot_value(mode, k, tg)
            dst[r, s + 2] = _slot_value(mode, k, tb)
        if bind[q, 5] != 0.0:
            ar, ag, ab = min(max(tr, 0.0), 1.0), min(max(tg, 0.0), 1.0), min(max(tb, 0.0), 1.0)
    return ar, ag, ab


@nb.njit(inline="always", **JIT)
def textured_albedo(m, u, v, mat_tex, bind, meta, data, albedo):
    """Material m's albedo (r, g, b) at (u, v): its albedo texture's value (clamped to [0, 1]), or
    ``albedo[m]`` when no texture gives it."""
    for q in range(mat_tex[m, 0], mat_tex[m, 0] + mat_tex[m, 1]):
        if bind[q, 5] != 0.0:
            tr, tg, tb = tex_eval(int(bind[q, 0]), u, v, meta, data)
            return min(max(tr, 0.0), 1.0), min(max(tg, 0.0), 1.0), min(max(tb, 0.0), 1.0)
    return albedo[m, 0], albedo[m, 1], albedo[m, 2]


@nb.njit(parallel=True, **JIT)
def texture_rows(tri, b1, b2, p, mat, mats):
    """Parameter rows of the textured hits of a batch: row i of the result is material mat[i]'s
    row, textured at hit i (triangle tri[i], barycentrics (b1[i], b2[i]), point p[i]).

    Returns ``row`` (n,) int64 (mat[i] for untextured materials and misses, M + j for the j-th
    textured hit) and the extended tables code (M + T,), prm (M + T, NPARAM), smooth (M + T,),
    albedo (M + T, 3) whose rows [0, M) are the scene's (``mats``,
    :class:`~nlnrc_style.kernels.bundles.Materials`)."""
    tex = mats.tex
    mat_tex, bind, meta, data = tex.mat_tex, tex.bind, tex.meta, tex.data
    tri_uv, uv_kind, to_object, tri_shape = tex.tri_uv, tex.uv_kind, tex.to_object, tex.tri_shape
    code, prm, smooth, albedo = mats.code, mats.prm, mats.smooth, mats.albedo
    n = mat.shape[0]
    nm = code.shape[0]
    row = np.empty(n, np.int64)
    j = 0
    for i in range(n):
        m = mat[i]
        if m >= 0 and mat_tex[m, 1] > 0:
            row[i] = nm + j
            j += 1
        else:
            row[i] = m
    code2 = np.empty(nm + j, np.int64)
    prm2 = np.empty((nm + j, prm.shape[1]))
    smooth2 = np.empty(nm + j, np.bool_)
    albedo2 = np.empty((nm + j, 3))
    code2[:nm] = code
    prm2[:nm] = prm
    smooth2[:nm] = smooth
    albedo2[:nm] = albedo
    for i in nb.prange(n):
        r = row[i]
        if r < nm:
            continue
        m = mat[i]
        f = tri[i]
        u, v = hit_uv(f, b1[i], b2[i], p[i, 0], p[i, 1], p[i, 2], tri_shape[f], tri_uv, uv_kind, to_object)
        code2[r] = code[m]
        smooth2[r] = smooth[m]
        ar, ag, ab = textured_row(m, u, v, prm, prm2, r, mat_tex, bind, meta, data, albedo)
        albedo2[r, 0], albedo2[r, 1], albedo2[r, 2] = ar, ag, ab
    return row, code2, prm2, smooth2, albedo2


@nb.njit(parallel=True, **JIT)
def hit_uvs(tri, b1, b2, p, tri_uv, uv_kind, to_object, tri_shape):
    """Texture coordinates (n, 2) of hits on triangles ``tri`` at barycentrics (b1, b2), points p."""
    n = tri.shape[0]
    out = np.empty((n, 2))
    for i in nb.prange(n):
        f = tri[i]
        out[i, 0], out[i, 1] = hit_uv(f, b1[i], b2[i], p[i, 0], p[i, 1], p[i, 2], tri_shape[f], tri_uv, uv_kind,
                                      to_object)
    return out


@nb.njit(parallel=True, **JIT)
def eval_textures(t, u, v, meta, data, one=False):
    """RGB (n, 3) of textures t (n,) at (u, v) (n,) each (``one``: one-channel lookups; tests and
    the Python front end)."""
    n = t.shape[0]
    out = np.empty((n, 3))
    for i in nb.prange(n):
        out[i, 0], out[i, 1], out[i, 2] = tex_eval(t[i], u[i], v[i], meta, data, one)
    return out
