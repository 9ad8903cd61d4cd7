"""Per-vertex stages of the wavefront path tracer, compiled.

Each kernel processes one wavefront (n live paths at the same depth), with ``prange`` unless noted:

* :func:`shade` - the base tracer's whole vertex: interaction, MIS-weighted emission, light
  sampling (the shadow ray and its contribution), BSDF sampling and Russian roulette; serial, for
  one part of the wavefront per thread, compacting the surviving paths in place;
* :func:`interact_terms`, :func:`light_terms`, :func:`scatter` - the same steps apart, for the
  path tree and the cache, which need the emitted radiance and the vertex between them.

Scene data arrive as the arrays of :class:`SceneArrays`. Random dimensions follow
:mod:`nlnrc_style.rng`.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT
from .bsdf_kernels import PERTURBED, bsdf_eval_pdf, bsdf_sample, concentric_disk, sampled_lobe
from .env_kernels import env_eval, env_pdf, env_sample
from .rng_kernels import GOLDEN, mix64, uniform
from .texture_kernels import emitted, hit_uv, perturb_row, textured_row

EM_AREA, EM_CONSTANT, EM_POINT, EM_DIRECTIONAL, EM_SPOT, EM_ENVMAP = 0, 1, 2, 3, 4, 5
FRAME_MESH, FRAME_SPHERE, FRAME_DISK = 0, 1, 2  # must match nlnrc_style.scene.model
# Must match nlnrc_style.rng.
DIM_BOUNCE0, DIMS_PER_BOUNCE = 4, 8
OFF_LIGHT_SELECT, OFF_LIGHT_U, OFF_BSDF_LOBE, OFF_BSDF_U, OFF_RR = 0, 1, 3, 4, 6
INV_FOUR_PI = 0.25 / math.pi
OFFSET_REL = 2.0e-5  # see nlnrc_style.tracing


@nb.njit(**JIT)
def offset_scale(px, py, pz, extent):
    return OFFSET_REL * (max(abs(px), abs(py), abs(pz)) + extent / 64.0)


@nb.njit(**JIT)
def power_heuristic(a, b):
    a2 = a * a
    s = a2 + b * b
    return a2 / s if s > 0.0 else 0.0


@nb.njit(**JIT)
def basis(nx, ny, nz):
    """Duff et al. 2017 orthonormal basis (s, t) for unit n."""
    sign = 1.0 if nz >= 0.0 else -1.0
    a = -1.0 / (sign + nz)
    b = nx * ny * a
    return (1.0 + sign * nx * nx * a, sign * b, -sign * nx), (b, sign + ny * ny * a, -ny)


# Scene arrays reach the kernels in named bundles (kernels.bundles: Geo, Lights, Materials), taken
# apart by name once per kernel call; the per-ray device functions below take the arrays
# themselves and are inlined (see kernels.bundles for why).
@nb.njit(inline="always", **JIT)
def surface(tri_p, tri_n, tri_shape, tri_sphere, tri_flat, shape_center, shape_radius, shape_flip, shape_material,
            tri_emitter, f, b1, b2, dx, dy, dz):
    """Hit point and oriented shading normal on triangle ``f`` at barycentrics (b1, b2) (arrays of
    the ``geo`` bundle).

    Returns (px, py, pz, nx, ny, nz, cos_o, shape, material, emitter); n is the mesh-oriented
    shading normal, cos_o = n . (-d)."""
    b0 = 1.0 - b1 - b2
    px = b0 * tri_p[f, 0, 0] + b1 * tri_p[f, 1, 0] + b2 * tri_p[f, 2, 0]
    py = b0 * tri_p[f, 0, 1] + b1 * tri_p[f, 1, 1] + b2 * tri_p[f, 2, 1]
    pz = b0 * tri_p[f, 0, 2] + b1 * tri_p[f, 1, 2] + b2 * tri_p[f, 2, 2]
    sh = tri_shape[f]
    if tri_sphere[f]:
        # Analytic sphere: the exact normal at the hit. The point stays on the traced triangle: the
        # true surface lies up to the tessellation's sagitta (~5e-5 r) outside it, more than the
        # spawn offset, so a ray leaving a projected point inwards hit the same triangle again.
        cx, cy, cz = px - shape_center[sh, 0], py - shape_center[sh, 1], pz - shape_center[sh, 2]
        ln = math.sqrt(cx * cx + cy * cy + cz * cz)
        cx, cy, cz = cx / ln, cy / ln, cz / ln
        fl = shape_flip[sh]
        nx, ny, nz = cx * fl, cy * fl, cz * fl
    elif tri_flat[f]:
        # Flat triangle: its (unit) vertex normal, no interpolation.
        nx, ny, nz = tri_n[f, 0, 0], tri_n[f, 0, 1], tri_n[f, 0, 2]
    else:
        nx = b0 * tri_n[f, 0, 0] + b1 * tri_n[f, 1, 0] + b2 * tri_n[f, 2, 0]
        ny = b0 * tri_n[f, 0, 1] + b1 * tri_n[f, 1, 1] + b2 * tri_n[f, 2, 1]
        nz = b0 * tri_n[f, 0, 2] + b1 * tri_n[f, 1, 2] + b2 * tri_n[f, 2, 2]
        ln = math.sqrt(nx * nx + ny * ny + nz * nz)
        nx, ny, nz = nx / ln, ny / ln, nz / ln
    cos_o = -(dx * nx + dy * ny + dz * nz)
    return px, py, pz, nx, ny, nz, cos_o, sh, shape_material[sh], tri_emitter[f]


@nb.njit(inline="always", **JIT)
def shading_basis(nx, ny, nz, aniso, f, sh, px, py, pz, tri_dpdu, shape_frame, shape_frame_origin, shape_frame_axis):
    """Tangents (s, t) of the shading frame with unit normal n at point p of triangle f, shape sh.

    Isotropic BSDFs do not depend on the tangents: they get :func:`basis` (the fast path). For an
    anisotropic one (``aniso``) s is the shape's dp/du made orthogonal to n, as in Mitsuba 3:
    the face's dp/du for meshes, the longitude direction axis x (p - c) for spheres, the radial
    p - c for disks; t = n x s. A degenerate dp/du falls back to :func:`basis`."""
    if aniso:
        k = shape_frame[sh]
        if k == FRAME_SPHERE:
            ax, ay, az = shape_frame_axis[sh, 0], shape_frame_axis[sh, 1], shape_frame_axis[sh, 2]
            qx = px - shape_frame_origin[sh, 0]
            qy = py - shape_frame_origin[sh, 1]
            qz = pz - shape_frame_origin[sh, 2]
            ux, uy, uz = ay * qz - az * qy, az * qx - ax * qz, ax * qy - ay * qx
        elif k == FRAME_DISK:
            ux = px - shape_frame_origin[sh, 0]
            uy = py - shape_frame_origin[sh, 1]
            uz = pz - shape_frame_origin[sh, 2]
        else:
            ux, uy, uz = tri_dpdu[f, 0], tri_dpdu[f, 1], tri_dpdu[f, 2]
        dn = ux * nx + uy * ny + uz * nz
        sx, sy, sz = ux - dn * nx, uy - dn * ny, uz - dn * nz
        ls = math.sqrt(sx * sx + sy * sy + sz * sz)
        lu = math.sqrt(ux * ux + uy * uy + uz * uz)
        if ls > 1e-6 * lu and ls > 0.0:
            sx, sy, sz = sx / ls, sy / ls, sz / ls
            return (sx, sy, sz), (ny * sz - nz * sy, nz * sx - nx * sz, nx * sy - ny * sx)
    return basis(nx, ny, nz)


@nb.njit(inline="always", **JIT)
def store_vertex(i, tri_ng, mat_twosided, f, px, py, pz, nx, ny, nz, cos_o, m, d, p, ng, frame, wo_l, sh, tri_dpdu,
                 shape_frame, shape_frame_origin, shape_frame_axis, mat_aniso):
    """Write vertex i: position, geometric normal, shading frame (normal flipped to the viewer
    for two-sided materials; tangents by :func:`shading_basis`) and the local direction to the
    viewer. Returns the final normal."""
    if mat_twosided[m] and cos_o < 0.0:
        nx, ny, nz = -nx, -ny, -nz
    s, tt = shading_basis(nx, ny, nz, mat_aniso[m], f, sh, px, py, pz, tri_dpdu, shape_frame, shape_frame_origin,
                          shape_frame_axis)
    wox, woy, woz = -d[i, 0], -d[i, 1], -d[i, 2]
    p[i, 0], p[i, 1], p[i, 2] = px, py, pz
    ng[i, 0], ng[i, 1], ng[i, 2] = tri_ng[f, 0], tri_ng[f, 1], tri_ng[f, 2]
    frame[i, 0, 0], frame[i, 0, 1], frame[i, 0, 2] = s
    frame[i, 1, 0], frame[i, 1, 1], frame[i, 1, 2] = tt
    frame[i, 2, 0], frame[i, 2, 1], frame[i, 2, 2] = nx, ny, nz
    wo_l[i, 0] = wox * s[0] + woy * s[1] + woz * s[2]
    wo_l[i, 1] = wox * tt[0] + woy * tt[1] + woz * tt[2]
    wo_l[i, 2] = wox * nx + woy * ny + woz * nz
    return nx, ny, nz


@nb.njit(**JIT)
def emission_mis(prev_delta, prev_pdf, t, cos_o, area, n_emitters):
    """MIS weight of emission reached by BSDF sampling against light sampling."""
    if prev_delta:
        return 1.0
    return power_heuristic(prev_pdf, t * t / (cos_o * area * n_emitters))


@nb.njit(**JIT)
def _spawn(px, py, pz, ngx, ngy, ngz, dx, dy, dz, extent):
    side = 1.0 if dx * ngx + dy * ngy + dz * ngz >= 0.0 else -1.0
    o = side * offset_scale(px, py, pz, extent)
    return px + o * ngx, py + o * ngy, pz + o * ngz


#: The R3 sequence's steps (Roberts 2018): 1 / phi3^k, phi3 = 1.2207440846... (x^4 = x + 1).
_R3_A1 = 0.8191725133961645
_R3_A2 = 0.6710436067037893
_R3_A3 = 0.5497004779019703


@nb.njit(inline="always", **JIT)
def sample_emitter(em_type, em_radiance, em_pos, em_area, em_tri_start, em_tri_count, em_tris, em_cdf, env_img,
                   env_cdf, env_meta, k, base, px, py, pz, tri_p, tri_ng, extent, etex, lattice=-1):
    """Pick an emitter uniformly and sample it from point p (arrays of the ``lights`` bundle; an
    area light with a radiance texture, em_pos[e, 0] >= 0, looks it up through ``etex``, see
    texture_kernels.emitted).

    Returns (ok, dx, dy, dz, Le/pdf (3), 1/pdf, dist, delta, emitter, triangle, qx, qy, qz): direction
    to the light, shadow-ray length, inverse solid-angle pdf (0 for delta lights) and the sampled
    point. The inverse pdf needs no division (cos_l A n_emitters / d^2 with 1/d^2 from 1/d), which
    shortens the chain of dependent divisions every light sample waits on.

    ``lattice`` >= 0: the point j = lattice of a randomly shifted Kronecker lattice, the key's
    three numbers shifted by j (1/phi3, 1/phi3^2, 1/phi3^3) modulo 1 (phi3 the plastic number's
    generalised golden ratio): samples j = 0 .. K-1 of one key spread evenly over the light
    (each on its own uniform, so their mean stays unbiased)."""
    ne = em_type.shape[0]
    us = uniform(k, base + OFF_LIGHT_SELECT)
    u1 = uniform(k, base + OFF_LIGHT_U)
    u2 = uniform(k, base + OFF_LIGHT_U + 1)
    if lattice >= 0:
        us = (us + lattice * _R3_A1) % 1.0
        u1 = (u1 + lattice * _R3_A2) % 1.0
        u2 = (u2 + lattice * _R3_A3) % 1.0
    e = min(int(us * ne), ne - 1)
    ure = us * ne - e
    et = em_type[e]
    if et == EM_AREA:
        # Pick a triangle by area, then a uniform point on it.
        a0, cnt = em_tri_start[e], em_tri_count[e]
        lo, hi = 0, cnt - 1
        while lo < hi:
            mid = (lo + hi) // 2
            if em_cdf[a0 + mid] <= ure:
                lo = mid + 1
            else:
                hi = mid
        f = em_tris[a0 + lo]
        su = math.sqrt(u1)
        b1 = 1.0 - su
        b2 = u2 * su
        b0 = 1.0 - b1 - b2
        qx = b0 * tri_p[f, 0, 0] + b1 * tri_p[f, 1, 0] + b2 * tri_p[f, 2, 0]
        qy = b0 * tri_p[f, 0, 1] + b1 * tri_p[f, 1, 1] + b2 * tri_p[f, 2, 1]
        qz = b0 * tri_p[f, 0, 2] + b1 * tri_p[f, 1, 2] + b2 * tri_p[f, 2, 2]
        dx, dy, dz = qx - px, qy - py, qz - pz
        d2 = dx * dx + dy * dy + dz * dz
        dd = math.sqrt(d2)
        if dd <= 0.0:
            return False, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, False, e, f, qx, qy, qz
        inv_dd = 1.0 / dd
        dx, dy, dz = dx * inv_dd, dy * inv_dd, dz * inv_dd
        cos_l = -(dx * tri_ng[f, 0] + dy * tri_ng[f, 1] + dz * tri_ng[f, 2])
        if cos_l <= 0.0:
            return False, dx, dy, dz, 0.0, 0.0, 0.0, 0.0, 0.0, False, e, f, qx, qy, qz
        g = cos_l * (em_area[e] * ne) * (inv_dd * inv_dd)
        # The shadow ray must end in front of the light's plane although its origin is moved off p
        # (by offset_scale(p), along p's normal), parallel to d: at the light the ray is cos_l to
        # its plane, so the margin along it is the wanted clearance divided by cos_l (a fixed
        # 4 offset_scale(q) let grazing rays from points farther from the origin than the light
        # reach the light's own triangle and count as occluded: an emissive sphere lit the walls
        # of a box around it 2-30 % too dark).
        margin = (4.0 * offset_scale(qx, qy, qz, extent) + 2.0 * offset_scale(px, py, pz, extent)) / cos_l
        if em_pos[e, 0] >= 0.0:
            lr, lg, lb = emitted(int(em_pos[e, 0]), f, b1, b2, qx, qy, qz, etex)
            return True, dx, dy, dz, lr * g, lg * g, lb * g, g, dd - margin, False, e, f, qx, qy, qz
        return (True, dx, dy, dz, em_radiance[e, 0] * g, em_radiance[e, 1] * g, em_radiance[e, 2] * g,
                g, dd - margin, False, e, f, qx, qy, qz)
    if et == EM_CONSTANT:
        z = 1.0 - 2.0 * u2
        r = math.sqrt(max(0.0, 1.0 - z * z))
        phi = 2.0 * math.pi * u1
        g = ne / INV_FOUR_PI
        return (True, r * math.cos(phi), r * math.sin(phi), z, em_radiance[e, 0] * g,
                em_radiance[e, 1] * g, em_radiance[e, 2] * g, g, np.inf, False, e, -1, 0.0, 0.0, 0.0)
    if et == EM_ENVMAP:
        dx, dy, dz, pd = env_sample(env_img, env_cdf, env_meta, u1, u2)
        if not pd > 0.0:
            return False, dx, dy, dz, 0.0, 0.0, 0.0, 0.0, 0.0, False, e, -1, 0.0, 0.0, 0.0
        g = ne / pd
        lr, lg, lb = env_eval(env_img, env_meta, dx, dy, dz)
        return True, dx, dy, dz, lr * g, lg * g, lb * g, g, np.inf, False, e, -1, 0.0, 0.0, 0.0
    if et == EM_DIRECTIONAL:
        # em_pos holds the unit direction towards the light; the light point is reported outside
        # the scene's bounds along it.
        ux, uy, uz = em_pos[e, 0], em_pos[e, 1], em_pos[e, 2]
        far = 4.0 * extent
        return (True, ux, uy, uz, em_radiance[e, 0] * ne, em_radiance[e, 1] * ne, em_radiance[e, 2] * ne, 0.0,
                np.inf, True, e, -1, px + far * ux, py + far * uy, pz + far * uz)
    dx, dy, dz = em_pos[e, 0] - px, em_pos[e, 1] - py, em_pos[e, 2] - pz
    d2 = dx * dx + dy * dy + dz * dz
    dd = math.sqrt(d2)
    if dd <= 0.0:
        return False, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0, True, e, -1, em_pos[e, 0], em_pos[e, 1], em_pos[e, 2]
    s = ne / d2
    if et == EM_SPOT:
        # Falloff with the angle between the axis and the direction from the light to p.
        ux, uy, uz = dx / dd, dy / dd, dz / dd
        c = -(ux * em_pos[e, 3] + uy * em_pos[e, 4] + uz * em_pos[e, 5])
        if c <= em_pos[e, 6]:
            return False, ux, uy, uz, 0.0, 0.0, 0.0, 0.0, 0.0, True, e, -1, em_pos[e, 0], em_pos[e, 1], em_pos[e, 2]
        if c < em_pos[e, 7]:
            s *= (em_pos[e, 8] - math.acos(min(c, 1.0))) * em_pos[e, 9]
        return (True, ux, uy, uz, em_radiance[e, 0] * s, em_radiance[e, 1] * s, em_radiance[e, 2] * s,
                0.0, dd, True, e, -1, em_pos[e, 0], em_pos[e, 1], em_pos[e, 2])
    return (True, dx / dd, dy / dd, dz / dd, em_radiance[e, 0] * s, em_radiance[e, 1] * s, em_radiance[e, 2] * s,
            0.0, dd, True, e, -1, em_pos[e, 0], em_pos[e, 1], em_pos[e, 2])


@nb.njit(**JIT)
def light_mis(inv_pdf, pdf_bsdf):
    """Power-heuristic weight of a light sample, pdf^2 / (pdf^2 + pdf_bsdf^2), from 1/pdf."""
    x = pdf_bsdf * inv_pdf
    return 1.0 / (1.0 + x * x)


@nb.njit(inline="always", **JIT)
def nee_weight(dx, dy, dz, s, tt, n, wl, inv_pdf, delta, code, prm, row):
    """BSDF value times the MIS weight of a light sample in world direction d at a vertex with
    shading frame (s, tt, n) and local direction to the viewer wl (3-tuples): (fr, fg, fb)."""
    wix = dx * s[0] + dy * s[1] + dz * s[2]
    wiy = dx * tt[0] + dy * tt[1] + dz * tt[2]
    wiz = dx * n[0] + dy * n[1] + dz * n[2]
    fr, fg, fb, pb = bsdf_eval_pdf(code, prm, row, wl[0], wl[1], wl[2], wix, wiy, wiz)
    w = 1.0 if delta else light_mis(inv_pdf, pb)
    return fr * w, fg * w, fb * w


@nb.njit(inline="always", **JIT)
def nee_factor(i, ok, dx, dy, dz, inv_pdf, delta, frame, wo_l, code, prm, row):
    """:func:`nee_weight` at vertex i of stored frames and directions; 0 when not ``ok``."""
    if not ok:
        return 0.0, 0.0, 0.0
    s = (frame[i, 0, 0], frame[i, 0, 1], frame[i, 0, 2])
    tt = (frame[i, 1, 0], frame[i, 1, 1], frame[i, 1, 2])
    n = (frame[i, 2, 0], frame[i, 2, 1], frame[i, 2, 2])
    return nee_weight(dx, dy, dz, s, tt, n, (wo_l[i, 0], wo_l[i, 1], wo_l[i, 2]), inv_pdf, delta, code, prm, row)


@nb.njit(inline="always", **JIT)
def continue_path(k, base, code, prm, row, wlx, wly, wlz, s, tt, nx, ny, nz, br, bg, bb, eta, rr_active):
    """Sample the BSDF in the frame (s, t, n), update throughput and eta, play Russian roulette.

    Returns (dx, dy, dz, br, bg, bb, eta, pdf, delta, alive, lobe, event_eta) with d the world
    direction, ``lobe`` the sampled lobe (bsdf_kernels.LOBE_*) and ``event_eta`` the relative IOR
    of this event (wi, wo and it rebuild the half-vector, :func:`nlnrc_style.frames.half_vector`)."""
    ul = uniform(k, base + OFF_BSDF_LOBE)
    u1 = uniform(k, base + OFF_BSDF_U)
    u2 = uniform(k, base + OFF_BSDF_U + 1)
    r = bsdf_sample(code, prm, row, wlx, wly, wlz, ul, u1, u2)
    wx, wy, wz = r[0], r[1], r[2]
    dx = wx * s[0] + wy * tt[0] + wz * nx
    dy = wx * s[1] + wy * tt[1] + wz * ny
    dz = wx * s[2] + wy * tt[2] + wz * nz
    br, bg, bb = br * r[3], bg * r[4], bb * r[5]
    et = eta * r[8]
    bmax = max(br, bg, bb)
    ok = bmax > 0.0
    if ok and rr_active:
        q = min(bmax * et * et, 0.95)
        if uniform(k, base + OFF_RR) < q:
            br, bg, bb = br / q, bg / q, bb / q
        else:
            ok = False
    lobe = sampled_lobe(code, prm, row, wlx, wly, wlz, wx, wy, wz, ul, r[7], r[3] > 0.0 or r[4] > 0.0 or r[5] > 0.0)
    return dx, dy, dz, br, bg, bb, et, r[6], r[7], ok, lobe, r[8]


@nb.njit(parallel=True, **JIT)
def scatter(key, depth, p, ng, frame, wo_l, mat, beta, eta, mats, rr_active, extent):
    """BSDF sampling, throughput update and Russian roulette at n stored vertices (mat -1: none).

    Returns new origins (n, 3), directions (n, 3), beta (n, 3), eta (n,), pdf (n,), delta (n,),
    ``alive`` (n,) bool, and the sampled event: lobe (n,) int8 (bsdf_kernels.LOBE_*, LOBE_NONE
    where nothing was sampled) and its relative IOR (n,). Roulette (when ``rr_active``) keeps a
    path with probability min(max(beta) eta^2, 0.95) and divides beta by it."""
    mat_code, mat_prm = mats.code, mats.prm
    n = p.shape[0]
    o_new = np.empty((n, 3))
    d_new = np.empty((n, 3))
    b_new = np.empty((n, 3))
    e_new = np.empty(n)
    pdf = np.empty(n)
    delta = np.empty(n, np.bool_)
    alive = np.empty(n, np.bool_)
    lobe = np.full(n, -1, np.int8)
    ev_eta = np.ones(n)
    base = DIM_BOUNCE0 + depth * DIMS_PER_BOUNCE
    for i in nb.prange(n):
        k = key[i]
        m = mat[i]
        if m < 0:
            alive[i] = False
            continue
        s = (frame[i, 0, 0], frame[i, 0, 1], frame[i, 0, 2])
        tt = (frame[i, 1, 0], frame[i, 1, 1], frame[i, 1, 2])
        dx, dy, dz, br, bg, bb, et, pd, dl, ok, lb, ee = continue_path(
            k, base, mat_code[m], mat_prm, m, wo_l[i, 0], wo_l[i, 1], wo_l[i, 2], s, tt, frame[i, 2, 0],
            frame[i, 2, 1], frame[i, 2, 2], beta[i, 0], beta[i, 1], beta[i, 2], eta[i], rr_active)
        ox, oy, oz = _spawn(p[i, 0], p[i, 1], p[i, 2], ng[i, 0], ng[i, 1], ng[i, 2], dx, dy, dz, extent)
        o_new[i, 0], o_new[i, 1], o_new[i, 2] = ox, oy, oz
        d_new[i, 0], d_new[i, 1], d_new[i, 2] = dx, dy, dz
        b_new[i, 0], b_new[i, 1], b_new[i, 2] = br, bg, bb
        e_new[i] = et
        pdf[i] = pd
        delta[i] = dl
        alive[i] = ok
        lobe[i] = lb
        ev_eta[i] = ee
    return o_new, d_new, b_new, e_new, pdf, delta, alive, lobe, ev_eta


@nb.njit(**JIT)
def compact_index(mask):
    """Indices where ``mask`` is true (serial prefix pass)."""
    n = mask.shape[0]
    out = np.empty(n, np.int64)
    c = 0
    for i in range(n):
        if mask[i]:
            out[c] = i
            c += 1
    return out[:c]


@nb.njit(parallel=True, **JIT)
def gather_rays(sel, o, d, tmax):
    """float32 ray arrays (and float32 tmax) of the selected rows (any input precision), for Embree."""
    n = sel.shape[0]
    o32 = np.empty((n, 3), np.float32)
    d32 = np.empty((n, 3), np.float32)
    t32 = np.empty(n, np.float32)
    for i in nb.prange(n):
        j = sel[i]
        for c in range(3):
            o32[i, c] = o[j, c]
            d32[i, c] = d[j, c]
        t32[i] = tmax[j]
    return o32, d32, t32


@nb.njit(**JIT)
def add_unoccluded(L, s_idx, occluded, contrib):
    """L[s_idx[i]] += contrib[i] where the shadow ray i was not blocked (serial; rows of one part)."""
    for i in range(occluded.shape[0]):
        if not occluded[i]:
            j = s_idx[i]
            for c in range(3):
                L[j, c] += contrib[i, c]


@nb.njit(**JIT)
def zero_non_finite(L):
    """Set rows of L (n, 3) holding a NaN or Inf to 0 (serial); returns how many there were."""
    bad = 0
    for i in range(L.shape[0]):
        if not (np.isfinite(L[i, 0]) and np.isfinite(L[i, 1]) and np.isfinite(L[i, 2])):
            L[i, 0] = L[i, 1] = L[i, 2] = 0.0
            bad += 1
    return bad


@nb.njit(parallel=True, **JIT)
def compact_paths(keep, o, d, beta, eta, pdf, delta, idx, key):
    """Gather the live paths' state; also float32 copies of the rays for Embree."""
    n = keep.shape[0]
    o2 = np.empty((n, 3))
    d2 = np.empty((n, 3))
    o32 = np.empty((n, 3), np.float32)
    d32 = np.empty((n, 3), np.float32)
    b2 = np.empty((n, 3))
    e2 = np.empty(n)
    p2 = np.empty(n)
    dl2 = np.empty(n, np.bool_)
    i2 = np.empty(n, np.int64)
    k2 = np.empty(n, np.uint64)
    for i in nb.prange(n):
        j = keep[i]
        for c in range(3):
            o2[i, c] = o[j, c]
            d2[i, c] = d[j, c]
            o32[i, c] = o[j, c]
            d32[i, c] = d[j, c]
            b2[i, c] = beta[j, c]
        e2[i] = eta[j]
        p2[i] = pdf[j]
        dl2[i] = delta[j]
        i2[i] = idx[j]
        k2[i] = key[j]
    return o2, d2, o32, d32, b2, e2, p2, dl2, i2, k2


@nb.njit(parallel=True, **JIT)
def camera_rays(flat, spp, seed_mix, width, height, tan_x, tan_y, R, origin, near_clip, far_clip,
                aperture, focus, offset, ftab):
    """Primary rays and path keys of flat sample indices (pixel * spp + sample), each sample's
    film point drawn from the reconstruction filter's inverse-CDF table ``ftab`` (see
    :func:`film_jitter`).

    ``offset`` (n, 2) float64 moves sample i's film position by offset[i] pixels, keeping its key
    and its lens sample (an image-space neighbour of the same camera path); zeros for none.
    Same maths as :meth:`nlnrc_style.scene.camera.Camera.generate_rays`. Returns o, d (n, 3)
    float64, their float32 copies, tmax (n,) float32 and keys (n,) uint64."""
    n = flat.shape[0]
    o = np.empty((n, 3))
    d = np.empty((n, 3))
    o32 = np.empty((n, 3), np.float32)
    d32 = np.empty((n, 3), np.float32)
    t32 = np.empty(n, np.float32)
    keys = np.empty(n, np.uint64)
    for i in nb.prange(n):
        pix = flat[i] // spp
        smp = flat[i] % spp
        k = mix64(mix64(seed_mix ^ (np.uint64(pix) * GOLDEN)) + np.uint64(smp))
        keys[i] = k
        px, py, pz, wx, wy, wz, z, near_t = camera_ray(k, pix, offset[i, 0], offset[i, 1], width, height, tan_x, tan_y,
                                                       R, origin, near_clip, aperture, focus, ftab)
        store_camera_ray(i, px, py, pz, wx, wy, wz, z, near_t, far_clip, o, d, o32, d32, t32)
    return o, d, o32, d32, t32, keys


@nb.njit(inline="always", **JIT)
def store_camera_ray(i, px, py, pz, wx, wy, wz, z, near_t, far_clip, o, d, o32, d32, t32):
    """Row i of a camera ray batch from :func:`camera_ray_at`'s results: origin o and direction d
    (n, 3) float64, their float32 copies and the far clip's ray length t32 (n,) float32."""
    o[i, 0], o[i, 1], o[i, 2] = px, py, pz
    d[i, 0], d[i, 1], d[i, 2] = wx, wy, wz
    for c in range(3):
        o32[i, c] = o[i, c]
        d32[i, c] = d[i, c]
    t32[i] = far_clip / z - near_t


@nb.njit(inline="always", **JIT)
def camera_ray(k, pix, off_x, off_y, width, height, tan_x, tan_y, R, origin, near_clip, aperture, focus, ftab):
    """The camera ray of key k through pixel ``pix``, its film point moved by (off_x, off_y)
    pixels (the lens sample is the key's whatever the offset). Returns the origin (3), the unit
    direction (3), the camera-space z of the direction and the near-clip distance."""
    jx, jy, lx, ly = camera_sample(k, aperture, ftab, pix, width, height)
    return camera_ray_at(pix, jx, jy, lx, ly, off_x, off_y, width, height, tan_x, tan_y, R, origin, near_clip,
                         aperture, focus)


@nb.njit(inline="always", **JIT)
def camera_sample(k, aperture, ftab, pix, width, height):
    """The film jitter (jx, jy) of key k from the corner of pixel ``pix`` of a width x height
    film (:func:`film_jitter` of table ``ftab``) and the unit-disk lens point (lx, ly) (0
    without an aperture)."""
    lx = ly = 0.0
    if aperture > 0.0:
        lx, ly = concentric_disk(uniform(k, 2), uniform(k, 3))
    jx = film_jitter(uniform(k, 0), ftab, pix % width, width)
    return jx, film_jitter(uniform(k, 1), ftab, pix // width, height), lx, ly


@nb.njit(inline="always", **JIT)
def _table_cdf(ftab, x):
    """The probability (0..1) that the inverse-CDF table ``ftab`` (T,) puts below x."""
    n = ftab.shape[0]
    if x <= ftab[0]:
        return 0.0
    if x >= ftab[n - 1]:
        return 1.0
    lo, hi = 0, n - 1  # ftab[lo] <= x < ftab[hi]
    while hi - lo > 1:
        mid = (lo + hi) >> 1
        if ftab[mid] <= x:
            lo = mid
        else:
            hi = mid
    return (lo + (x - ftab[lo]) / (ftab[hi] - ftab[lo])) / (n - 1)


@nb.njit(inline="always", **JIT)
def film_jitter(u, ftab, cell, size):
    """A sample's film offset along one axis (pixels from the corner of its pixel, number
    ``cell`` of ``size``) for uniform u: 1/2 plus the reconstruction filter's inverse CDF
    ``ftab`` (T,) at u, linearly interpolated, with the filter cut to the film (as Mitsuba,
    which splats only samples on the film: a pixel near the border weighs its filter over the
    film alone). u itself for an empty table (the pixel box).
    See :class:`nlnrc_style.scene.rfilter.ReconstructionFilter`."""
    n = ftab.shape[0]
    if n == 0:
        return u
    lo = -0.5 - cell  # the film's edges, from the pixel's centre
    hi = size - 0.5 - cell
    if lo > ftab[0] or hi < ftab[n - 1]:
        a = _table_cdf(ftab, lo)
        u = a + u * (_table_cdf(ftab, hi) - a)
    t = u * (n - 1)
    i = min(int(t), n - 2)
    return 0.5 + ftab[i] + (ftab[i + 1] - ftab[i]) * (t - i)


@nb.njit(inline="always", **JIT)
def camera_ray_at(pix, jx, jy, lx, ly, off_x, off_y, width, height, tan_x, tan_y, R, origin, near_clip, aperture,
                  focus):
    """:func:`camera_ray` from a camera sample (:func:`camera_sample`): image neighbours of one
    camera path share it and differ only in (off_x, off_y). ``aperture`` < 0: orthographic
    (parallel rays from the near plane; tan_x, tan_y are the view's half extents)."""
    # The offset is added to the jittered film point (+ 0.0 without one: the same value).
    fx = ((pix % width) + jx + off_x) / width
    fy = ((pix // width) + jy + off_y) / height
    x = (1.0 - 2.0 * fx) * tan_x
    y = (1.0 - 2.0 * fy) * tan_y
    if aperture < 0.0:
        wx, wy, wz = R[0, 2], R[1, 2], R[2, 2]
        ln = math.sqrt(wx * wx + wy * wy + wz * wz)
        px = R[0, 0] * x + R[0, 1] * y + R[0, 2] * near_clip + origin[0]
        py = R[1, 0] * x + R[1, 1] * y + R[1, 2] * near_clip + origin[1]
        pz = R[2, 0] * x + R[2, 1] * y + R[2, 2] * near_clip + origin[2]
        return px, py, pz, wx / ln, wy / ln, wz / ln, 1.0, near_clip  # tmax = far - near
    z = 1.0
    ox = oy = 0.0
    if aperture > 0.0:
        ox, oy = aperture * lx, aperture * ly
        x, y, z = x * focus - ox, y * focus - oy, focus
    ln = math.sqrt(x * x + y * y + z * z)
    x, y, z = x / ln, y / ln, z / ln
    near_t = near_clip / z
    wx = R[0, 0] * x + R[0, 1] * y + R[0, 2] * z
    wy = R[1, 0] * x + R[1, 1] * y + R[1, 2] * z
    wz = R[2, 0] * x + R[2, 1] * y + R[2, 2] * z
    ln = math.sqrt(wx * wx + wy * wy + wz * wz)
    wx, wy, wz = wx / ln, wy / ln, wz / ln
    px = R[0, 0] * ox + R[0, 1] * oy + origin[0] + wx * near_t
    py = R[1, 0] * ox + R[1, 1] * oy + origin[1] + wy * near_t
    pz = R[2, 0] * ox + R[2, 1] * oy + origin[2] + wz * near_t
    return px, py, pz, wx, wy, wz, z, near_t


# -- path-tree (SRE) stages: emission and light terms kept apart, so styles can see them --------
@nb.njit(parallel=True, **JIT)
def interact_terms(tri, u, v, t, d, prev_pdf, prev_delta, count_emission, geo, lights, write_aov, root, aov,
                   mat_albedo, cam_origin, cam_forward):
    """Surface interactions and the emission they see, kept apart from any accumulator.

    tri, u, v, t : (n,) hit triangle (-1 = miss), barycentrics, distance ; d (n, 3) ray direction ;
    geo, lights : scene bundles ; with ``write_aov`` the first-hit AOVs of row i go to
    ``aov`` (:class:`~nlnrc_style.kernels.bundles.Aovs`) row root[i].

    Returns p, ng, frame, wo_local, material (-1 = miss), shape, emitter, Le (n, 3) (unweighted,
    0 when not seen) and w_bsdf (n,), the MIS weight of BSDF sampling for that emission."""
    n = tri.shape[0]
    p = np.empty((n, 3))
    ng = np.empty((n, 3))
    frame = np.empty((n, 3, 3))
    wo_l = np.empty((n, 3))
    mat = np.full(n, -1, np.int64)
    shape = np.full(n, -1, np.int64)
    emit = np.full(n, -1, np.int64)
    le = np.zeros((n, 3))
    w_b = np.ones(n)
    tri_p, tri_n, tri_ng, tri_shape, tri_sphere = geo.tri_p, geo.tri_n, geo.tri_ng, geo.tri_shape, geo.tri_sphere
    shape_center, shape_radius, shape_flip = geo.shape_center, geo.shape_radius, geo.shape_flip
    shape_material, mat_twosided = geo.shape_material, geo.mat_twosided
    tri_emitter, tri_flat = geo.tri_emitter, geo.tri_flat
    tri_dpdu, shape_frame, shape_frame_origin = geo.tri_dpdu, geo.shape_frame, geo.shape_frame_origin
    shape_frame_axis, mat_aniso = geo.shape_frame_axis, geo.mat_aniso
    em_radiance, em_area, em_pos, etex = lights.em_radiance, lights.em_area, lights.em_pos, lights.etex
    n_emitters = max(lights.em_type.shape[0], 1)
    aov_albedo, aov_normal, aov_depth, aov_shape = aov.albedo, aov.normal, aov.depth, aov.shape
    for i in nb.prange(n):
        f = tri[i]
        if f < 0:
            continue
        px, py, pz, nx, ny, nz, cos_o, sh, m, e = surface(
            tri_p, tri_n, tri_shape, tri_sphere, tri_flat, shape_center, shape_radius, shape_flip, shape_material,
            tri_emitter, f, u[i], v[i], d[i, 0], d[i, 1], d[i, 2])
        if count_emission and e >= 0 and cos_o > 0.0:
            w_b[i] = emission_mis(prev_delta[i], prev_pdf[i], t[i], cos_o, em_area[e], n_emitters)
            if em_pos[e, 0] >= 0.0:
                le[i, 0], le[i, 1], le[i, 2] = emitted(int(em_pos[e, 0]), f, np.float64(u[i]), np.float64(v[i]), px,
                                                       py, pz, etex)
            else:
                for c in range(3):
                    le[i, c] = em_radiance[e, c]
            emit[i] = e
        nx, ny, nz = store_vertex(i, tri_ng, mat_twosided, f, px, py, pz, nx, ny, nz, cos_o, m, d, p, ng, frame, wo_l,
                                  sh, tri_dpdu, shape_frame, shape_frame_origin, shape_frame_axis, mat_aniso)
        mat[i] = m
        shape[i] = sh
        if write_aov:
            j = root[i]
            for c in range(3):
                aov_albedo[j, c] = mat_albedo[m, c]
            aov_normal[j, 0], aov_normal[j, 1], aov_normal[j, 2] = nx, ny, nz
            aov_depth[j] = ((px - cam_origin[0]) * cam_forward[0] + (py - cam_origin[1]) * cam_forward[1]
                            + (pz - cam_origin[2]) * cam_forward[2])
            aov_shape[j] = sh
    return p, ng, frame, wo_l, mat, shape, emit, le, w_b


@nb.njit(parallel=True, **JIT)
def light_terms(key, depth, p, ng, frame, wo_l, mat, beta, mats, lights, geo, extent, lattice=None):
    """Next-event estimation with the emitted radiance kept apart: contribution = fw * Le.
    ``lattice`` (n,) int64 or None: row i takes point lattice[i] of its key's shifted lattice
    (:func:`sample_emitter`; rows sharing a key with points 0 .. K-1 are K well-spread samples).

    Returns fw (n, 3) (beta f w_MIS / pdf; for point and spot lights beta f n_emitters / d^2, for
    a directional light beta f n_emitters), Le (n, 3) (the radiance the sample brings: an
    environment map's in the sampled direction, a spot's intensity times its falloff, a
    directional light's irradiance), the sampled emitter triangle (n,) (-1 unless an area
    light), the sampled point (n, 3), shadow origins, directions, tmax and ``valid``."""
    n = p.shape[0]
    em_type, em_radiance, em_pos, em_area = lights.em_type, lights.em_radiance, lights.em_pos, lights.em_area
    em_tri_start, em_tri_count = lights.em_tri_start, lights.em_tri_count
    em_tris, em_cdf = lights.em_tris, lights.em_cdf
    env_img, env_cdf, env_meta, etex = lights.env_img, lights.env_cdf, lights.env_meta, lights.etex
    mat_code, mat_prm, mat_smooth = mats.code, mats.prm, mats.smooth
    tri_p, tri_ng = geo.tri_p, geo.tri_ng
    ne = em_type.shape[0]
    fw = np.zeros((n, 3))
    le = np.zeros((n, 3))
    ytri = np.full(n, -1, np.int64)
    y = np.zeros((n, 3))
    so = np.empty((n, 3))
    sd = np.empty((n, 3))
    tmax = np.zeros(n)
    valid = np.zeros(n, np.bool_)
    base = DIM_BOUNCE0 + depth * DIMS_PER_BOUNCE
    for i in nb.prange(n):
        m = mat[i]
        if ne == 0 or m < 0 or not mat_smooth[m]:
            continue
        px, py, pz = p[i, 0], p[i, 1], p[i, 2]
        j = -1
        if lattice is not None:
            j = lattice[i]
        ok, dx, dy, dz, lr, lg, lb, inv_pdf, dist, delta, e, f, qx, qy, qz = sample_emitter(
            em_type, em_radiance, em_pos, em_area, em_tri_start, em_tri_count, em_tris, em_cdf, env_img, env_cdf,
            env_meta, key[i], base, px, py, pz, tri_p, tri_ng, extent, etex, j)
        fr, fg, fb = nee_factor(i, ok, dx, dy, dz, inv_pdf, delta, frame, wo_l, mat_code[m], mat_prm, m)
        if not (fr > 0.0 or fg > 0.0 or fb > 0.0):
            continue
        et = em_type[e]
        if et == EM_DIRECTIONAL:
            ratio = float(ne)
        else:
            ratio = ne / (dist * dist) if delta else inv_pdf
        fw[i, 0], fw[i, 1], fw[i, 2] = beta[i, 0] * fr * ratio, beta[i, 1] * fg * ratio, beta[i, 2] * fb * ratio
        if et == EM_ENVMAP or et == EM_SPOT or et == EM_DIRECTIONAL or (et == EM_AREA and em_pos[e, 0] >= 0.0):
            # The sample's radiance varies (a map, a falloff, a texture) or has no 1 / d^2: Le/pdf / ratio.
            le[i, 0], le[i, 1], le[i, 2] = lr / ratio, lg / ratio, lb / ratio
        else:
            for c in range(3):
                le[i, c] = em_radiance[e, c]
        ytri[i] = f
        y[i, 0], y[i, 1], y[i, 2] = qx, qy, qz
        ox, oy, oz = _spawn(px, py, pz, ng[i, 0], ng[i, 1], ng[i, 2], dx, dy, dz, extent)
        so[i, 0], so[i, 1], so[i, 2] = ox, oy, oz
        sd[i, 0], sd[i, 1], sd[i, 2] = dx, dy, dz
        tmax[i] = dist
        valid[i] = True
    return fw, le, ytri, y, so, sd, tmax, valid


@nb.njit(**JIT)
def shading_normals(tri, b1, b2, d, geo):
    """Shading normals (n, 3) at barycentrics (b1, b2) of triangles ``tri`` seen along ``d``: the
    kernels' own ``surface`` and the two-sided flip of ``store_vertex``, so a light-sampled emitter
    point gets the normal a BSDF hit at the same point would."""
    tri_p, tri_n, tri_shape, tri_sphere, tri_flat = geo.tri_p, geo.tri_n, geo.tri_shape, geo.tri_sphere, geo.tri_flat
    shape_center, shape_radius, shape_flip = geo.shape_center, geo.shape_radius, geo.shape_flip
    shape_material, tri_emitter, mat_twosided = geo.shape_material, geo.tri_emitter, geo.mat_twosided
    n = tri.shape[0]
    out = np.empty((n, 3))
    for i in range(n):
        px, py, pz, nx, ny, nz, cos_o, sh, m, e = surface(
            tri_p, tri_n, tri_shape, tri_sphere, tri_flat, shape_center, shape_radius, shape_flip, shape_material,
            tri_emitter, tri[i], b1[i], b2[i], d[i, 0], d[i, 1], d[i, 2])
        if mat_twosided[m] and cos_o < 0.0:
            nx, ny, nz = -nx, -ny, -nz
        out[i, 0], out[i, 1], out[i, 2] = nx, ny, nz
    return out


@nb.njit(**JIT)
def back_hits(tri, b1, b2, d, geo):
    """(n,) bool: the hits (triangles ``tri``, barycentrics (b1, b2), seen along ``d``; -1: a miss)
    on a twosided material from its back, whose stored shading frame ``store_vertex`` flipped."""
    n = tri.shape[0]
    out = np.zeros(n, np.bool_)
    mat_twosided = geo.mat_twosided
    for i in range(n):
        if tri[i] < 0:
            continue
        r = surface(geo.tri_p, geo.tri_n, geo.tri_shape, geo.tri_sphere, geo.tri_flat, geo.shape_center,
                    geo.shape_radius, geo.shape_flip, geo.shape_material, geo.tri_emitter, tri[i], b1[i], b2[i],
                    d[i, 0], d[i, 1], d[i, 2])
        out[i] = mat_twosided[r[8]] and r[6] < 0.0
    return out


@nb.njit(parallel=True, **JIT)
def spawn_rays(p, ng, d, extent):
    """Origins (n, 3) of rays leaving points p along d, offset along the geometric normals ng to
    the side d goes (the spawn of :func:`scatter`, so a ray spawned at the same vertex in the same
    direction starts at the same point bit for bit)."""
    n = p.shape[0]
    o = np.empty((n, 3))
    for i in nb.prange(n):
        o[i, 0], o[i, 1], o[i, 2] = _spawn(p[i, 0], p[i, 1], p[i, 2], ng[i, 0], ng[i, 1], ng[i, 2], d[i, 0], d[i, 1],
                                           d[i, 2], extent)
    return o


@nb.njit(**JIT)
def child_key(k, child, salt):
    """Key of child stream ``child`` of key k (same hash as :func:`nlnrc_style.rng.child_key`)."""
    c = mix64(np.uint64(child) + np.uint64(salt) * np.uint64(0x100000001B3) + GOLDEN + np.uint64(1))
    return mix64(k ^ c)


@nb.njit(parallel=True, **JIT)
def child_keys(keys, child, salt):
    """Keys of child streams ``child`` (n,) of ``keys`` (n,)."""
    n = keys.shape[0]
    out = np.empty(n, np.uint64)
    for i in nb.prange(n):
        out[i] = child_key(keys[i], child[i], salt)
    return out


@nb.njit(parallel=True, **JIT)
def gather_vertices(rows, p, ng, frame, wo_l, mat, le, key):
    """Vertex records of ``rows`` (children of styled vertices reuse their parent's vertex)."""
    n = rows.shape[0]
    p2 = np.empty((n, 3))
    ng2 = np.empty((n, 3))
    fr2 = np.empty((n, 3, 3))
    wo2 = np.empty((n, 3))
    m2 = np.empty(n, np.int64)
    le2 = np.empty((n, 3))
    k2 = np.empty(n, np.uint64)
    for i in nb.prange(n):
        j = rows[i]
        for c in range(3):
            p2[i, c] = p[j, c]
            ng2[i, c] = ng[j, c]
            wo2[i, c] = wo_l[j, c]
            le2[i, c] = le[j, c]
            for r in range(3):
                fr2[i, r, c] = frame[j, r, c]
        m2[i] = mat[j]
        k2[i] = key[j]
    return p2, ng2, fr2, wo2, m2, le2, k2


@nb.njit(**JIT)
def count_into(acc, idx):
    """acc[idx[i]] += 1 for every i (serial, repeated indices allowed)."""
    for i in range(idx.shape[0]):
        acc[idx[i]] += 1.0


@nb.njit(parallel=True, **JIT)
def add_unoccluded_product(value, slot, sel, occluded, fw, le):
    """value[slot[sel[i]]] += fw[sel[i]] * le[sel[i]] where shadow ray i was not blocked."""
    for i in nb.prange(sel.shape[0]):
        if not occluded[i]:
            j = sel[i]
            for c in range(3):
                value[slot[j], c] += fw[j, c] * le[j, c]


# A vertex as the two steps below read it: a tuple of floats (free to index), because a call with
# more than 30 arguments is compiled as f(*args), which numba cannot inline.
#   vtx = (px, py, pz, nx, ny, nz, sx, sy, sz, tx, ty, tz, wlx, wly, wlz, ngx, ngy, ngz, b0, b1, b2, eta)
# with (s, t, n) the shading frame, wl the local direction to the viewer, ng the geometric normal
# and b the path throughput.
@nb.njit(inline="always", **JIT)
def light_sample_into(k, base, m, r, vtx, j, em_type, em_radiance, em_pos, em_area, em_tri_start, em_tri_count,
                      em_tris, em_cdf, env_img, env_cdf, env_meta, tri_p, tri_ng, mat_code, mat_prm, mat_smooth,
                      extent, n_shadow, so32, sd32, st32, s_idx, contrib, etex):
    """Light sampling at vertex ``vtx`` (material m, parameters in row r of ``mat_prm``) of the
    path with key k that adds to row j.

    A sample that can contribute is appended as shadow ray ``n_shadow`` (so32, sd32, st32 float32,
    s_idx = j, contrib = radiance added when unoccluded). Returns the new n_shadow."""
    if em_type.shape[0] == 0 or not mat_smooth[m]:
        return n_shadow
    px, py, pz = vtx[0], vtx[1], vtx[2]
    ok, dx, dy, dz, lr, lg, lb, inv_pdf, dist, delta, ei, fi, qx, qy, qz = sample_emitter(
        em_type, em_radiance, em_pos, em_area, em_tri_start, em_tri_count, em_tris, em_cdf, env_img, env_cdf,
        env_meta, k, base, px, py, pz, tri_p, tri_ng, extent, etex)
    if not ok:
        return n_shadow
    fr, fg, fb = nee_weight(dx, dy, dz, (vtx[6], vtx[7], vtx[8]), (vtx[9], vtx[10], vtx[11]), (vtx[3], vtx[4], vtx[5]),
                            (vtx[12], vtx[13], vtx[14]), inv_pdf, delta, mat_code[m], mat_prm, r)
    cr, cg, cb = vtx[18] * fr * lr, vtx[19] * fg * lg, vtx[20] * fb * lb
    if not (cr > 0.0 or cg > 0.0 or cb > 0.0):
        return n_shadow
    ox, oy, oz = _spawn(px, py, pz, vtx[15], vtx[16], vtx[17], dx, dy, dz, extent)
    q = n_shadow
    contrib[q, 0], contrib[q, 1], contrib[q, 2] = cr, cg, cb
    so32[q, 0], so32[q, 1], so32[q, 2] = ox, oy, oz
    sd32[q, 0], sd32[q, 1], sd32[q, 2] = dx, dy, dz
    st32[q] = dist
    s_idx[q] = j
    return n_shadow + 1


@nb.njit(inline="always", **JIT)
def continue_into(k, base, m, pr, vtx, j, r, ref, rr_active, mat_code, mat_prm, extent, n_alive, o32, d32, d, beta,
                  eta, prev_pdf, prev_delta, key, idx, root, refs):
    """BSDF sampling and Russian roulette at vertex ``vtx`` (material m, parameters in row pr of
    ``mat_prm``) of the path with key k, row j, tree root r, block reference ``ref``. A path that
    goes on is written as row ``n_alive`` of the compacted state (the arrays of
    :class:`~nlnrc_style.kernels.bundles.PathArrays`). Returns the new n_alive."""
    s, tt = (vtx[6], vtx[7], vtx[8]), (vtx[9], vtx[10], vtx[11])
    dx, dy, dz, br, bg, bb, et, pd, dl, ok, lb, ee = continue_path(
        k, base, mat_code[m], mat_prm, pr, vtx[12], vtx[13], vtx[14], s, tt, vtx[3], vtx[4], vtx[5], vtx[18],
        vtx[19], vtx[20], vtx[21], rr_active)
    if not ok:
        return n_alive
    ox, oy, oz = _spawn(vtx[0], vtx[1], vtx[2], vtx[15], vtx[16], vtx[17], dx, dy, dz, extent)
    q = n_alive
    o32[q, 0], o32[q, 1], o32[q, 2] = ox, oy, oz
    d32[q, 0], d32[q, 1], d32[q, 2] = dx, dy, dz
    d[q, 0], d[q, 1], d[q, 2] = dx, dy, dz
    beta[q, 0], beta[q, 1], beta[q, 2] = br, bg, bb
    eta[q] = et
    prev_pdf[q] = pd
    prev_delta[q] = dl
    key[q] = k
    idx[q] = j
    root[q] = r
    refs[q] = ref
    return n_alive + 1


@nb.njit(parallel=True, **JIT)
def shade(hits, tri_offset, paths, L, depth, count_emission, do_continue, rr_active, geo, lights, mats, env_radiance,
          has_env, extent, write_aov, aov, cam_origin, cam_forward, shadow, count_nodes, row_nodes):
    """One fused vertex of the plain path tracer for the n = len(hits.geom) paths in rows [0, n)
    of ``paths`` (:class:`~nlnrc_style.kernels.bundles.PathArrays`), from Embree's raw hits
    (``hits``: geom, prim (n,) int32, -1 for a miss ; u, v, t (n,) float32 ; global triangle =
    tri_offset[geom] + prim): the named stages interaction, emission, light sampling and BSDF
    sampling with Russian roulette, without storing the vertex (same maths as
    :func:`interact_terms`, :func:`light_terms` and :func:`scatter` in sequence). Serial: the
    caller runs one part of the wavefront per thread.

    Adds emission to ``L[idx]``. The paths that continue are compacted in place, in order, into
    rows [0, n_alive) of ``paths`` (the float32 rays are those of the next intersection). The
    shadow rays are written compacted into rows [0, n_shadow) of ``shadow``
    (:class:`~nlnrc_style.kernels.bundles.ShadowRays`, s_idx = row of ``L``). With ``write_aov``
    the first-hit AOVs of row i go to ``aov`` row idx[i]; with ``count_nodes`` each hit adds 1 to
    ``row_nodes[idx[i]]`` (the path tree's node counts, per row of ``L``).

    Returns (n_alive, n_shadow, n_hit).

    The serial loop sits in a one-iteration ``prange``: numba then compiles it as a separate
    (gufunc) function, which runs this body ~1.7x faster than a plain loop; the counters are
    private to it. Call it with one numba thread (``numba.set_num_threads(1)`` in the worker)."""
    geom, prim, u, v, t = hits.geom, hits.prim, hits.u, hits.v, hits.t
    n = geom.shape[0]
    tri_p, tri_n, tri_ng, tri_shape, tri_sphere = geo.tri_p, geo.tri_n, geo.tri_ng, geo.tri_shape, geo.tri_sphere
    shape_center, shape_radius, shape_flip = geo.shape_center, geo.shape_radius, geo.shape_flip
    shape_material, mat_twosided = geo.shape_material, geo.mat_twosided
    tri_emitter, tri_flat = geo.tri_emitter, geo.tri_flat
    tri_dpdu, shape_frame, shape_frame_origin = geo.tri_dpdu, geo.shape_frame, geo.shape_frame_origin
    shape_frame_axis, mat_aniso = geo.shape_frame_axis, geo.mat_aniso
    em_type, em_radiance, em_pos, em_area = lights.em_type, lights.em_radiance, lights.em_pos, lights.em_area
    em_tri_start, em_tri_count = lights.em_tri_start, lights.em_tri_count
    em_tris, em_cdf = lights.em_tris, lights.em_cdf
    env_img, env_cdf, env_meta, etex = lights.env_img, lights.env_cdf, lights.env_meta, lights.etex
    mat_code, mat_prm, mat_smooth, mat_albedo = mats.code, mats.prm, mats.smooth, mats.albedo
    tex = mats.tex
    mat_tex, tex_bind, tex_meta, tex_data = tex.mat_tex, tex.bind, tex.meta, tex.data
    tri_uv, uv_kind, to_object = tex.tri_uv, tex.uv_kind, tex.to_object
    scratch = mat_code.shape[0]  # the scratch row of a textured hit (Materials.with_scratch)
    d, o32, d32, beta, eta = paths.d, paths.o32, paths.d32, paths.beta, paths.eta
    prev_pdf, prev_delta, key, idx, root, refs = (paths.prev_pdf, paths.prev_delta, paths.key, paths.idx, paths.root,
                                                  paths.ref)
    so32, sd32, st32, s_idx, contrib = shadow.so32, shadow.sd32, shadow.st32, shadow.s_idx, shadow.contrib
    aov_albedo, aov_normal, aov_depth, aov_shape = aov.albedo, aov.normal, aov.depth, aov.shape
    ne = em_type.shape[0]
    n_em = max(ne, 1)
    base = DIM_BOUNCE0 + depth * DIMS_PER_BOUNCE
    out = np.zeros(3, np.int64)
    for _ in nb.prange(1):  # one iteration: see the docstring
        n_alive = 0
        n_shadow = 0
        n_hit = 0
        for i in range(n):
            # Embree's hit as it came (per-shape geometry and primitive, float32 u, v, t).
            g = geom[i]
            f = tri_offset[g] + prim[i] if g >= 0 else -1
            j = idx[i]
            # Row i is read before rows <= i are written (in-place compaction).
            b0, b1, b2 = beta[i, 0], beta[i, 1], beta[i, 2]
            if f < 0:
                if has_env and count_emission:
                    if env_meta[19] > 0.0:  # an environment map
                        er, eg, eb = env_eval(env_img, env_meta, d[i, 0], d[i, 1], d[i, 2])
                        lp = env_pdf(env_img, env_cdf, env_meta, d[i, 0], d[i, 1], d[i, 2])
                        w = 1.0 if prev_delta[i] else power_heuristic(prev_pdf[i], lp / n_em)
                        L[j, 0] += b0 * er * w
                        L[j, 1] += b1 * eg * w
                        L[j, 2] += b2 * eb * w
                    else:
                        w = 1.0 if prev_delta[i] else power_heuristic(prev_pdf[i], INV_FOUR_PI / n_em)
                        L[j, 0] += b0 * env_radiance[0] * w
                        L[j, 1] += b1 * env_radiance[1] * w
                        L[j, 2] += b2 * env_radiance[2] * w
                continue
            n_hit += 1
            if count_nodes:
                row_nodes[j] += 1.0
            dix, diy, diz = d[i, 0], d[i, 1], d[i, 2]
            px, py, pz, nx, ny, nz, cos_o, sh, m, e = surface(
                tri_p, tri_n, tri_shape, tri_sphere, tri_flat, shape_center, shape_radius, shape_flip, shape_material,
                tri_emitter, f, np.float64(u[i]), np.float64(v[i]), dix, diy, diz)
            if count_emission and e >= 0 and cos_o > 0.0:
                w = emission_mis(prev_delta[i], prev_pdf[i], np.float64(t[i]), cos_o, em_area[e], n_em)
                if em_pos[e, 0] >= 0.0:
                    er, eg, eb = emitted(int(em_pos[e, 0]), f, np.float64(u[i]), np.float64(v[i]), px, py, pz, etex)
                    L[j, 0] += b0 * er * w
                    L[j, 1] += b1 * eg * w
                    L[j, 2] += b2 * eb * w
                else:
                    L[j, 0] += b0 * em_radiance[e, 0] * w
                    L[j, 1] += b1 * em_radiance[e, 1] * w
                    L[j, 2] += b2 * em_radiance[e, 2] * w
            back = mat_twosided[m] and cos_o < 0.0
            if back:
                nx, ny, nz = -nx, -ny, -nz
            r = m
            if mat_tex[m, 1] > 0:
                tu, tv = hit_uv(f, np.float64(u[i]), np.float64(v[i]), px, py, pz, sh, tri_uv, uv_kind, to_object)
                ar, ag, ab = textured_row(m, tu, tv, mat_prm, mat_prm, scratch, mat_tex, tex_bind, tex_meta, tex_data,
                                          mat_albedo)
                r = scratch
                if write_aov:
                    aov_albedo[j, 0], aov_albedo[j, 1], aov_albedo[j, 2] = ar, ag, ab
            elif write_aov:
                for c in range(3):
                    aov_albedo[j, c] = mat_albedo[m, c]
            if write_aov:
                aov_normal[j, 0], aov_normal[j, 1], aov_normal[j, 2] = nx, ny, nz
                aov_depth[j] = ((px - cam_origin[0]) * cam_forward[0] + (py - cam_origin[1]) * cam_forward[1]
                                + (pz - cam_origin[2]) * cam_forward[2])
                aov_shape[j] = sh
            if not do_continue:
                continue
            s, tt = shading_basis(nx, ny, nz, mat_aniso[m], f, sh, px, py, pz, tri_dpdu, shape_frame,
                                  shape_frame_origin, shape_frame_axis)
            if mat_code[m] & PERTURBED:  # a bump or normal map (always textured: r is the scratch row)
                perturb_row(mat_prm, r, back, f, sh, px, py, pz, s, tt, (nx, ny, nz),
                            (tri_ng[f, 0], tri_ng[f, 1], tri_ng[f, 2]), tri_p, tri_uv, uv_kind, to_object)
            wox, woy, woz = -dix, -diy, -diz
            wlx = wox * s[0] + woy * s[1] + woz * s[2]
            wly = wox * tt[0] + woy * tt[1] + woz * tt[2]
            wlz = wox * nx + woy * ny + woz * nz
            k = key[i]
            vtx = (px, py, pz, nx, ny, nz, s[0], s[1], s[2], tt[0], tt[1], tt[2], wlx, wly, wlz, tri_ng[f, 0],
                   tri_ng[f, 1], tri_ng[f, 2], b0, b1, b2, eta[i])
            n_shadow = light_sample_into(k, base, m, r, vtx, j, em_type, em_radiance, em_pos, em_area, em_tri_start,
                                         em_tri_count, em_tris, em_cdf, env_img, env_cdf, env_meta, tri_p, tri_ng,
                                         mat_code, mat_prm, mat_smooth, extent, n_shadow, so32, sd32, st32, s_idx,
                                         contrib, etex)
            n_alive = continue_into(k, base, m, r, vtx, j, root[i], refs[i], rr_active, mat_code, mat_prm, extent,
                                    n_alive, o32, d32, d, beta, eta, prev_pdf, prev_delta, key, idx, root, refs)
        out[0], out[1], out[2] = n_alive, n_shadow, n_hit
    return out[0], out[1], out[2]


@nb.njit(parallel=True, **JIT)
def child_bounce(rows, child, salt, depth, rr_active, p, ng, frame, wo_l, mat, le, pkey, root_in, ref_in, lights, geo,
                 mats, extent, x, paths, shadow):
    """The first step of n = len(rows) children of styled vertices, for one part (serial, like
    :func:`shade`): child i starts at vertex ``rows[i]`` of the wavefront's vertex records (p, ng,
    frame, wo_l, mat, le, pkey) with throughput 1 and key ``child_key(pkey[row], child[i], salt)``.

    Sets x[i] = Le of its vertex, samples a light (shadow rays compacted into ``shadow``, s_idx =
    i, as in :func:`shade`) and the BSDF; the children that go on are compacted into rows
    [0, n_alive) of ``paths`` with idx = i, root = root_in[i] and ref = ref_in[i] (a child
    references its parent vertex's block, no copy). Same maths as :func:`gather_vertices`,
    :func:`child_keys`, :func:`light_terms` and :func:`scatter` in sequence. Returns (n_alive,
    n_shadow)."""
    n = rows.shape[0]
    em_type, em_radiance, em_pos, em_area = lights.em_type, lights.em_radiance, lights.em_pos, lights.em_area
    em_tri_start, em_tri_count = lights.em_tri_start, lights.em_tri_count
    em_tris, em_cdf = lights.em_tris, lights.em_cdf
    env_img, env_cdf, env_meta, etex = lights.env_img, lights.env_cdf, lights.env_meta, lights.etex
    mat_code, mat_prm, mat_smooth = mats.code, mats.prm, mats.smooth
    tri_p, tri_ng = geo.tri_p, geo.tri_ng
    d, o32, d32, beta, eta = paths.d, paths.o32, paths.d32, paths.beta, paths.eta
    prev_pdf, prev_delta, key, idx, root, refs = (paths.prev_pdf, paths.prev_delta, paths.key, paths.idx, paths.root,
                                                  paths.ref)
    so32, sd32, st32, s_idx, contrib = shadow.so32, shadow.sd32, shadow.st32, shadow.s_idx, shadow.contrib
    base = DIM_BOUNCE0 + depth * DIMS_PER_BOUNCE
    out = np.zeros(2, np.int64)
    for _ in nb.prange(1):  # one iteration: see shade
        n_alive = 0
        n_shadow = 0
        for i in range(n):
            v = rows[i]
            x[i, 0], x[i, 1], x[i, 2] = le[v, 0], le[v, 1], le[v, 2]
            m = mat[v]
            k = child_key(pkey[v], child[i], salt)
            vtx = (p[v, 0], p[v, 1], p[v, 2], frame[v, 2, 0], frame[v, 2, 1], frame[v, 2, 2], frame[v, 0, 0],
                   frame[v, 0, 1], frame[v, 0, 2], frame[v, 1, 0], frame[v, 1, 1], frame[v, 1, 2], wo_l[v, 0],
                   wo_l[v, 1], wo_l[v, 2], ng[v, 0], ng[v, 1], ng[v, 2], 1.0, 1.0, 1.0, 1.0)
            n_shadow = light_sample_into(k, base, m, m, vtx, i, em_type, em_radiance, em_pos, em_area, em_tri_start,
                                         em_tri_count, em_tris, em_cdf, env_img, env_cdf, env_meta, tri_p, tri_ng,
                                         mat_code, mat_prm, mat_smooth, extent, n_shadow, so32, sd32, st32, s_idx,
                                         contrib, etex)
            n_alive = continue_into(k, base, m, m, vtx, i, root_in[i], ref_in[i], rr_active, mat_code, mat_prm,
                                    extent, n_alive, o32, d32, d, beta, eta, prev_pdf, prev_delta, key, idx, root,
                                    refs)
        out[0], out[1] = n_alive, n_shadow
    return out[0], out[1]
