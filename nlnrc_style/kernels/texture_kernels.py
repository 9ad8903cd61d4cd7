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
  channels written [2] (1 or 3), mode [3] (MODE_*), its constant k [4], [5] 1 when the value is
  also the material's albedo (the AOV and the cache's input), and [6] the row it writes: 0 the
  material's own, k = 1, 2 a blend's k-th nested BSDF's (the textured hit's row + k);
* ``mat_tex`` (M, 4): the range [start, start + count) of each material's rows of ``bind``, how
  many leading slots of its row its BSDF reads (those a textured row copies), and for a blend
  which nested BSDFs are textured (bit k - 1 for the k-th).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT
from .bsdf_kernels import PERTURBED, PFLAG_BUMP, PFLAG_SLOT, PFLAG_TWOSIDED_IN, PN_SLOT, PTAN_SLOT

UV_MESH, UV_SPHERE, UV_DISK = 0, 1, 2
TEX_BITMAP, TEX_CHECKER = 0, 1
WRAP_REPEAT, WRAP_MIRROR, WRAP_CLAMP = 0, 1, 2
#: How a texture value becomes parameter slots: as it is; times k (a plastic's diffuse divided by
#: 1 - its internal reflectance); x / (1 - k x) (the same with ``nonlinear``); 2 x - 1 (a normal
#: map's normal, three slots); k times the uv gradient of its one-channel value (a bump map's
#: height, two slots).
MODE_DIRECT, MODE_SCALED, MODE_NONLINEAR, MODE_NORMAL, MODE_GRAD = 0, 1, 2, 3, 4
META, BIND = 20, 7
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


@nb.njit(**JIT)
def tex_grad(t, u, v, meta, data):
    """Gradient (d/du, d/dv) of texture t's one-channel value (a colour's luminance) at (u, v),
    through its ``to_uv`` map, as Mitsuba's ``eval_1_grad``: that of the bilinear interpolation
    (0 for a nearest-filtered bitmap and for a checkerboard, which Mitsuba does not support)."""
    if meta[t, 0] != TEX_BITMAP or meta[t, 5] == 0.0:
        return 0.0, 0.0
    mu = meta[t, 7] * u + meta[t, 8] * v + meta[t, 9]
    mv = meta[t, 10] * u + meta[t, 11] * v + meta[t, 12]
    off, w, h, nc = int(meta[t, 1]), int(meta[t, 2]), int(meta[t, 3]), int(meta[t, 4])
    mode = int(meta[t, 6])
    fx = mu * w - 0.5
    fy = mv * h - 0.5
    x0f = math.floor(fx)
    y0f = math.floor(fy)
    ax = fx - x0f
    ay = fy - y0f
    x0, y0 = int(x0f), int(y0f)
    xa, xb = _wrap(x0, w, mode), _wrap(x0 + 1, w, mode)
    ya, yb = _wrap(y0, h, mode), _wrap(y0 + 1, h, mode)
    gx = 0.0
    gy = 0.0
    for c in range(3 if nc > 1 else 1):
        wc = LUM[c] if nc > 1 else 1.0
        f00 = _texel(data, off, w, nc, xa, ya, c)
        f10 = _texel(data, off, w, nc, xb, ya, c)
        f01 = _texel(data, off, w, nc, xa, yb, c)
        f11 = _texel(data, off, w, nc, xb, yb, c)
        gx += wc * ((1.0 - ay) * (f10 - f00) + ay * (f11 - f01))
        gy += wc * ((1.0 - ax) * (f01 - f00) + ax * (f11 - f10))
    gx *= w
    gy *= h
    return gx * meta[t, 7] + gy * meta[t, 10], gx * meta[t, 8] + gy * meta[t, 11]


@nb.njit(inline="always", **JIT)
def _slot_value(mode, k, x):
    if mode == MODE_SCALED:
        return k * x
    if mode == MODE_NONLINEAR:
        return x / (1.0 - k * x)
    if mode == MODE_NORMAL:
        return 2.0 * x - 1.0
    return x


@nb.njit(**JIT)
def textured_row(m, u, v, mat_prm, dst, r, mat_tex, bind, meta, data, albedo):
    """Write material m's parameter row, with its textures looked up at (u, v), into row r of
    ``dst``; returns its albedo (r, g, b): the textured one where a texture gives it, else
    ``albedo[m]``.

    A blend with textured nested BSDFs (mat_tex[m, 3]: bit k - 1 for its k-th) also writes the
    k-th one's textured row into row r + k and names it in its own row (BLEND slots 2, 4); its
    albedo is then the nested albedos mixed by the weight at (u, v)."""
    for c in range(mat_tex[m, 2]):
        dst[r, c] = mat_prm[m, c]
    kids = mat_tex[m, 3]
    for k in range(1, 3):
        if kids & k:
            child = int(mat_prm[m, 2 * k])
            for c in range(mat_tex[child, 2]):
                dst[r + k, c] = mat_prm[child, c]
            dst[r, 2 * k] = r + k
    ar, ag, ab = albedo[m, 0], albedo[m, 1], albedo[m, 2]
    a1r, a1g, a1b = ar, ag, ab
    a2r, a2g, a2b = ar, ag, ab
    if kids:  # the nested BSDFs' own albedos, until a texture gives theirs
        c1, c2 = int(mat_prm[m, 2]), int(mat_prm[m, 4])
        a1r, a1g, a1b = albedo[c1, 0], albedo[c1, 1], albedo[c1, 2]
        a2r, a2g, a2b = albedo[c2, 0], albedo[c2, 1], albedo[c2, 2]
    for q in range(mat_tex[m, 0], mat_tex[m, 0] + mat_tex[m, 1]):
        s = int(bind[q, 1])
        mode = int(bind[q, 3])
        k = bind[q, 4]
        sub = int(bind[q, 6])
        rr = r + sub
        if mode == MODE_GRAD:
            gu, gv = tex_grad(int(bind[q, 0]), u, v, meta, data)
            dst[rr, s], dst[rr, s + 1] = k * gu, k * gv
            continue
        tr, tg, tb = tex_eval(int(bind[q, 0]), u, v, meta, data, bind[q, 2] == 1.0)
        if bind[q, 2] == 1.0:
            dst[rr, s] = _slot_value(mode, k, LUM[0] * tr + LUM[1] * tg + LUM[2] * tb)
        else:
            dst[rr, s] = _slot_value(mode, k, tr)
            dst[rr, s + 1] = _slot_value(mode, k, tg)
            dst[rr, s + 2] = _slot_value(mode, k, tb)
        if bind[q, 5] != 0.0:
            cr, cg, cb = min(max(tr, 0.0), 1.0), min(max(tg, 0.0), 1.0), min(max(tb, 0.0), 1.0)
            if sub == 0:
                ar, ag, ab = cr, cg, cb
            elif sub == 1:
                a1r, a1g, a1b = cr, cg, cb
            else:
                a2r, a2g, a2b = cr, cg, cb
    if kids:
        w = min(max(dst[r, 0], 0.0), 1.0)
        return (1.0 - w) * a1r + w * a2r, (1.0 - w) * a1g + w * a2g, (1.0 - w) * a1b + w * a2b
    return ar, ag, ab


@nb.njit(inline="always", **JIT)
def _object_to_world(a, sh, x, y, z):
    """The linear part of shape sh's object-to-world map (the inverse of ``to_object``'s) applied
    to (x, y, z)."""
    m00, m01, m02 = a[sh, 0], a[sh, 1], a[sh, 2]
    m10, m11, m12 = a[sh, 4], a[sh, 5], a[sh, 6]
    m20, m21, m22 = a[sh, 8], a[sh, 9], a[sh, 10]
    c00, c01, c02 = m11 * m22 - m12 * m21, m02 * m21 - m01 * m22, m01 * m12 - m02 * m11
    c10, c11, c12 = m12 * m20 - m10 * m22, m00 * m22 - m02 * m20, m02 * m10 - m00 * m12
    c20, c21, c22 = m10 * m21 - m11 * m20, m01 * m20 - m00 * m21, m00 * m11 - m01 * m10
    det = m00 * c00 + m01 * c10 + m02 * c20
    inv = 1.0 / det if det != 0.0 else 0.0
    return ((c00 * x + c01 * y + c02 * z) * inv, (c10 * x + c11 * y + c12 * z) * inv,
            (c20 * x + c21 * y + c22 * z) * inv)


@nb.njit(**JIT)
def surface_derivatives(f, sh, px, py, pz, tri_p, tri_uv, uv_kind, to_object):
    """World dp/du and dp/dv (two 3-tuples) at point p of triangle f, shape sh, as Mitsuba 3's
    shapes give them: a mesh's from its face's uv map (the edges p1 - p0, p2 - p0 where that
    is degenerate), an analytic sphere's 2 pi (-y, x, 0) and pi (z cos phi, z sin phi, -r_xy) of
    the object-space point, a disk's (cos phi, sin phi, 0) and 2 pi r (-sin phi, cos phi, 0)."""
    k = uv_kind[sh]
    if k == UV_MESH:
        e0 = (tri_p[f, 1, 0] - tri_p[f, 0, 0], tri_p[f, 1, 1] - tri_p[f, 0, 1], tri_p[f, 1, 2] - tri_p[f, 0, 2])
        e1 = (tri_p[f, 2, 0] - tri_p[f, 0, 0], tri_p[f, 2, 1] - tri_p[f, 0, 1], tri_p[f, 2, 2] - tri_p[f, 0, 2])
        du0, dv0 = tri_uv[f, 1, 0] - tri_uv[f, 0, 0], tri_uv[f, 1, 1] - tri_uv[f, 0, 1]
        du1, dv1 = tri_uv[f, 2, 0] - tri_uv[f, 0, 0], tri_uv[f, 2, 1] - tri_uv[f, 0, 1]
        det = du0 * dv1 - dv0 * du1
        if det == 0.0:
            return e0, e1
        inv = 1.0 / det
        return ((dv1 * e0[0] - dv0 * e1[0]) * inv, (dv1 * e0[1] - dv0 * e1[1]) * inv,
                (dv1 * e0[2] - dv0 * e1[2]) * inv), ((du0 * e1[0] - du1 * e0[0]) * inv,
                                                     (du0 * e1[1] - du1 * e0[1]) * inv,
                                                     (du0 * e1[2] - du1 * e0[2]) * inv)
    a = to_object
    lx = a[sh, 0] * px + a[sh, 1] * py + a[sh, 2] * pz + a[sh, 3]
    ly = a[sh, 4] * px + a[sh, 5] * py + a[sh, 6] * pz + a[sh, 7]
    rd = math.sqrt(lx * lx + ly * ly)
    cp, sp = (lx / rd, ly / rd) if rd > 0.0 else (1.0, 0.0)
    if k == UV_DISK:
        c = 2.0 * math.pi * rd
        return _object_to_world(a, sh, cp, sp, 0.0), _object_to_world(a, sh, -sp * c, cp * c, 0.0)
    lz = a[sh, 8] * px + a[sh, 9] * py + a[sh, 10] * pz + a[sh, 11]
    ln = math.sqrt(lx * lx + ly * ly + lz * lz)
    if ln > 0.0:
        lx, ly, lz, rd = lx / ln, ly / ln, lz / ln, rd / ln
    du = _object_to_world(a, sh, -ly * 2.0 * math.pi, lx * 2.0 * math.pi, 0.0)
    if rd > 0.0:
        dv = _object_to_world(a, sh, lz * cp * math.pi, lz * sp * math.pi, -rd * math.pi)
    else:
        dv = _object_to_world(a, sh, math.pi, 0.0, 0.0)
    return du, dv


@nb.njit(**JIT)
def perturb_row(dst, r, back, f, sh, px, py, pz, s, t, n, ng, tri_p, tri_uv, uv_kind, to_object):
    """Finish the perturbed normal of a bump- or normal-mapped hit in row r of ``dst`` (slots
    PN_SLOT..+3, read by bsdf_kernels.perturbed_frame), given the hit's stored shading frame
    (s, t, n) (``back``: a twosided material hit from the back, whose stored frame is Mitsuba's
    turned half a turn about s: t and n negated).

    A normal map's 2 x - 1 (left there by :func:`textured_row`) is already in Mitsuba's shading
    frame; a bump map's height gradient (g_u, g_v) becomes Mitsuba's bumped normal
    cross(dp/du + n (g_u - n . dp/du), dp/dv + n (g_v - n . dp/dv)), turned to the side of the
    geometric normal ``ng`` and stated in that frame. A back hit then takes Mitsuba's twosided
    outside the map (the local z mirrored) or, with PFLAG_TWOSIDED_IN, inside it (the map's
    normal as it is, its sign chosen toward the viewer), both restated in the stored frame."""
    flags = int(dst[r, PFLAG_SLOT])
    if flags & PFLAG_BUMP:
        nx, ny, nz = (-n[0], -n[1], -n[2]) if back else (n[0], n[1], n[2])
        du, dv = surface_derivatives(f, sh, px, py, pz, tri_p, tri_uv, uv_kind, to_object)
        gu = dst[r, PN_SLOT] - (nx * du[0] + ny * du[1] + nz * du[2])
        gv = dst[r, PN_SLOT + 1] - (nx * dv[0] + ny * dv[1] + nz * dv[2])
        ux, uy, uz = du[0] + nx * gu, du[1] + ny * gu, du[2] + nz * gu
        vx, vy, vz = dv[0] + nx * gv, dv[1] + ny * gv, dv[2] + nz * gv
        cx, cy, cz = uy * vz - uz * vy, uz * vx - ux * vz, ux * vy - uy * vx
        if cx * ng[0] + cy * ng[1] + cz * ng[2] < 0.0:
            cx, cy, cz = -cx, -cy, -cz
        a = cx * s[0] + cy * s[1] + cz * s[2]
        b = cx * t[0] + cy * t[1] + cz * t[2]
        c = cx * nx + cy * ny + cz * nz
        if back:  # Mitsuba's frame has t = n x s with the unflipped n: -t here
            b = -b
        # Mitsuba 3.9's bump map orients its tangent by dp/du's world components read as a
        # direction of the shading frame (its frame() mixes the two; a normal map uses s).
        hx, hy, hz = du[0], du[1], du[2]
    else:
        a, b, c = dst[r, PN_SLOT], dst[r, PN_SLOT + 1], dst[r, PN_SLOT + 2]
        hx, hy, hz = 1.0, 0.0, 0.0
    if back:  # restated in the stored frame: (x, -y, -z) of Mitsuba's
        hy = -hy
        if flags & PFLAG_TWOSIDED_IN:
            a, hz = -a, -hz  # the map's normal as it is, turned to the viewer
        else:
            b = -b  # mirrored by the twosided outside the map
    dst[r, PTAN_SLOT], dst[r, PTAN_SLOT + 1], dst[r, PTAN_SLOT + 2] = hx, hy, hz
    dst[r, PN_SLOT], dst[r, PN_SLOT + 1], dst[r, PN_SLOT + 2] = a, b, c


@nb.njit(**JIT)
def emitted(t, f, b1, b2, px, py, pz, etex):
    """Radiance (r, g, b) of an area light whose radiance is texture t, at barycentrics (b1, b2) of
    its triangle f, point p; ``etex`` = (meta, data, tri_uv, uv_kind, to_object, tri_shape) of
    the scene's Textures tables."""
    meta, data, tri_uv, uv_kind, to_object, tri_shape = etex
    u, v = hit_uv(f, b1, b2, px, py, pz, tri_shape[f], tri_uv, uv_kind, to_object)
    return tex_eval(t, u, v, meta, data)


@nb.njit(**JIT)
def textured_albedo(m, u, v, mat_tex, bind, meta, data, albedo, mat_prm):
    """Material m's albedo (r, g, b) at (u, v): its albedo texture's value (clamped to [0, 1]), or
    ``albedo[m]`` when no texture gives it; a blend with textured nested BSDFs mixes theirs by
    its weight (as :func:`textured_row`)."""
    if mat_tex[m, 3]:
        row = np.empty((3, mat_prm.shape[1]))
        return textured_row(m, u, v, mat_prm, row, 0, mat_tex, bind, meta, data, albedo)
    for q in range(mat_tex[m, 0], mat_tex[m, 0] + mat_tex[m, 1]):
        if bind[q, 5] != 0.0:
            tr, tg, tb = tex_eval(int(bind[q, 0]), u, v, meta, data)
            return min(max(tr, 0.0), 1.0), min(max(tg, 0.0), 1.0), min(max(tb, 0.0), 1.0)
    return albedo[m, 0], albedo[m, 1], albedo[m, 2]


@nb.njit(parallel=True, **JIT)
def texture_rows(tri, b1, b2, p, mat, mats, frame, ng, back, tri_p):
    """Parameter rows of the textured hits of a batch: row i of the result is material mat[i]'s
    row, textured at hit i (triangle tri[i], barycentrics (b1[i], b2[i]), point p[i]); a bump- or
    normal-mapped one also gets its perturbed normal (:func:`perturb_row`) from the hit's stored
    shading frame frame[i] (3, 3), geometric normal ng[i] and ``back`` (n,) bool (a twosided
    material seen from the back); ``tri_p`` : the scene's triangles (T, 3, 3).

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
            j += 3 if mat_tex[m, 3] else 1  # a blend's textured nested BSDFs: two rows more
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
        if mat_tex[m, 3]:
            for k in range(1, 3):
                c = int(prm[m, 2 * k])
                code2[r + k], smooth2[r + k] = code[c], smooth[c]
                albedo2[r + k, 0], albedo2[r + k, 1], albedo2[r + k, 2] = albedo[c, 0], albedo[c, 1], albedo[c, 2]
        ar, ag, ab = textured_row(m, u, v, prm, prm2, r, mat_tex, bind, meta, data, albedo)
        albedo2[r, 0], albedo2[r, 1], albedo2[r, 2] = ar, ag, ab
        if code[m] & PERTURBED:
            perturb_row(prm2, r, back[i], f, tri_shape[f], p[i, 0], p[i, 1], p[i, 2],
                        (frame[i, 0, 0], frame[i, 0, 1], frame[i, 0, 2]),
                        (frame[i, 1, 0], frame[i, 1, 1], frame[i, 1, 2]),
                        (frame[i, 2, 0], frame[i, 2, 1], frame[i, 2, 2]), (ng[i, 0], ng[i, 1], ng[i, 2]), tri_p,
                        tri_uv, uv_kind, to_object)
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
