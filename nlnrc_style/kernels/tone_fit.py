"""Local inversion fits of image-space tone (supplemental S2.2, S2.4, S2.5).

At a path vertex ``y`` (3D) the caller has selected the ``k`` nearest anchor samples (positions
``x_i`` in 3D, image coordinates ``s_i`` in pixels), best first. These kernels map ``y`` to an
image coordinate ``s`` (pixels) with one of several local fits in a 2D chart plane through ``y``:

* chart (S2.5): centroid ``z_c`` of the candidates, ``t1`` the principal direction of their
  covariance, ``e1`` = ``t1`` projected into the plane normal to ``n`` (any perpendicular if
  ``t1`` is nearly parallel to ``n``), ``e2 = n x e1``; plane coordinates are
  ``p = ((x - z_c).e1, (x - z_c).e2)``;
* MLS fits (S2.5): Gaussian-weighted least squares with a linear or quadratic basis, or a blend;
* barycentric extrapolation (S2.2.1) from a triangle of candidates;
* the Moebius map (S2.4, Algorithm 1) through three candidates;
* mean value coordinates (Floater 2003) of the candidates ordered by angle around the query;
* the nearest candidate.

A fit that cannot be made (too few candidates, degenerate geometry, ill-conditioned normal
equations, non-finite result) falls back: asked method -> MLS_LINEAR (if not tried) ->
BARYCENTRIC -> NEAREST; NEAREST copies one anchor's ``s`` and never fails. Every fit is
invariant under rotations of the chart in its plane, so ``t1`` only fixes a convention and is
taken from C^16 (four squarings). Internally the plane coordinates are recentred on the query
and divided by a length scale (and the MLS fits are solved in coordinates about their weighted
centroid with unit weighted RMS radius); these change the rounding, not the map.

All inputs and outputs are float64; positions in scene units, image coordinates in pixels.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT

MLS_LINEAR = 0
MLS_QUADRATIC = 1
MLS_MIXED = 2
BARYCENTRIC = 3
MOEBIUS = 4
MVC = 5
NEAREST = 6
CLOSED_FORM = 7  # set by the caller, not produced here
FIRST_EDGE = 8  # returned for k = 0 (out left untouched); the caller applies its own fallback
METHOD_NAMES = ("mls_linear", "mls_quadratic", "mls_mixed", "barycentric", "moebius", "mvc", "nearest",
                "closed_form", "first_edge")

# Query within COINCIDENT_REL * (diagonal of the candidates' bounding box in the plane) of a
# candidate: that candidate's s is returned exactly.
COINCIDENT_REL = 1e-9
# MLS normal equations are solved only if the reciprocal 1-norm condition number of the matrix
# (basis in coordinates about the weighted centroid, unit weighted RMS radius) is at least
# RCOND_MIN. (No Jacobi equilibration: it would blow the rounding noise of a collinear set up to
# unit size and hide the degeneracy.) For the linear fit this is roughly (minor / major axis of the weighted
# candidate cloud)^2, so 1e-10 rejects clouds flatter than ~1e-5; the solve then loses at most
# ~eps / RCOND_MIN ~ 2e-6 relative precision.
RCOND_MIN = 1e-10
# Triangle quality q = 2 sqrt(3) |2 area| / (sum of squared edges), 1 for equilateral, ~sqrt(3) h / l
# for a thin one. The first three candidates are taken if q >= TRI_FIRST, else the best triangle
# of the first min(k, 6) if its q >= TRI_MIN, else the triangle fits fail.
TRI_FIRST = 1e-2
TRI_MIN = 1e-6
# Moebius: fail if the three targets are (nearly) coincident (|product of target differences| <
# MOEBIUS_DET of the unit-scaled targets) or if |c x + d| < MOEBIUS_POLE (|c x| + |d|) (query at
# the pole).
MOEBIUS_DET = 1e-12
MOEBIUS_POLE = 1e-10
# MVC: fail if |sum w| < MVC_SUM (sum |w|), or if the query lies on a polygon edge
# (1 + cos a < MVC_EDGE for the angle a between consecutive vertices).
MVC_SUM = 1e-12
MVC_EDGE = 1e-12

# Candidates whose projected bounding box diagonal is below SPREAD_MIN times the largest
# candidate offset from the query are one point to the fits (their differences are mostly
# rounding of the offsets, which a scale-free conditioning test would not see): NEAREST.
SPREAD_MIN = 1e-8

N_METHODS = 7  # codes 0..6 can be asked for
WORK_MAT = 96  # scratch floats for the small normal equations (2 x 36 + 3 x 6, rounded up)


# ---------------------------------------------------------------------------------------------
# chart

@nb.njit(**JIT)
def _unit_normal(n):
    """Unit vector along ``n`` (3,), robust to its scale; +z for a zero vector."""
    m = max(abs(n[0]), abs(n[1]), abs(n[2]))
    if not (m > 0.0 and m < np.inf):
        return 0.0, 0.0, 1.0
    a, b, c = n[0] / m, n[1] / m, n[2] / m
    r = math.sqrt(a * a + b * b + c * c)
    return a / r, b / r, c / r


@nb.njit(**JIT)
def _principal_direction(P, k):
    """(ok, t1) with t1 (3 floats, unit) the principal direction of the covariance of ``P[:k]``
    (K, 3), from the differences to the centroid divided by their largest component (scale
    safe; the 1/k factor does not change the eigenvectors). ok is False if the candidates
    coincide."""
    zx = 0.0
    zy = 0.0
    zz = 0.0
    for i in range(k):
        zx += P[i, 0]
        zy += P[i, 1]
        zz += P[i, 2]
    zx /= k
    zy /= k
    zz /= k
    m = 0.0
    for i in range(k):
        m = max(m, abs(P[i, 0] - zx), abs(P[i, 1] - zy), abs(P[i, 2] - zz))
    if not (m > 0.0 and m < np.inf):
        return False, 1.0, 0.0, 0.0
    inv = 1.0 / m
    cxx = cxy = cxz = cyy = cyz = czz = 0.0
    for i in range(k):
        dx = (P[i, 0] - zx) * inv
        dy = (P[i, 1] - zy) * inv
        dz = (P[i, 2] - zz) * inv
        cxx += dx * dx
        cxy += dx * dy
        cxz += dx * dz
        cyy += dy * dy
        cyz += dy * dz
        czz += dz * dz
    # C^16 by four squarings, each rescaled to unit trace (C is positive semidefinite, so the
    # trace bounds every entry and is >= the largest eigenvalue): its columns are all along t1
    # up to (lambda2 / lambda1)^16. Independent multiply-adds, unlike a normalised power iteration.
    for _ in range(4):
        tr = cxx + cyy + czz
        if not (tr > 0.0 and tr < np.inf):
            return False, 1.0, 0.0, 0.0
        it = 1.0 / tr
        cxx, cxy, cxz, cyy, cyz, czz = cxx * it, cxy * it, cxz * it, cyy * it, cyz * it, czz * it
        cxx, cxy, cxz, cyy, cyz, czz = (cxx * cxx + cxy * cxy + cxz * cxz,
                                        cxx * cxy + cxy * cyy + cxz * cyz,
                                        cxx * cxz + cxy * cyz + cxz * czz,
                                        cxy * cxy + cyy * cyy + cyz * cyz,
                                        cxy * cxz + cyy * cyz + cyz * czz,
                                        cxz * cxz + cyz * cyz + czz * czz)
    # the column of the largest diagonal entry (never orthogonal to t1 unless C = 0)
    if cxx >= cyy and cxx >= czz:
        vx, vy, vz = cxx, cxy, cxz
    elif cyy >= czz:
        vx, vy, vz = cxy, cyy, cyz
    else:
        vx, vy, vz = cxz, cyz, czz
    r = math.sqrt(vx * vx + vy * vy + vz * vz)
    if not (r > 0.0 and r < np.inf):
        return False, 1.0, 0.0, 0.0
    vx /= r
    vy /= r
    vz /= r
    return True, vx, vy, vz


@nb.njit(**JIT)
def chart_axes(P, k, n):
    """Chart axes (S2.5): e1, e2 (each 3 floats, unit, orthogonal to the unit ``n``) for the
    candidates ``P[:k]`` (K, 3) and the chart normal ``n`` (3,). Returns (e1x, e1y, e1z, e2x,
    e2y, e2z)."""
    nx, ny, nz = _unit_normal(n)
    ok, tx, ty, tz = _principal_direction(P, k)
    ex = ey = ez = 0.0
    r = 0.0
    if ok:
        t = tx * nx + ty * ny + tz * nz
        ex = tx - t * nx
        ey = ty - t * ny
        ez = tz - t * nz
        r = math.sqrt(ex * ex + ey * ey + ez * ez)
    if not (r > 1e-6):
        # t1 (nearly) parallel to n, or undefined: the axis least aligned with n, made perpendicular
        ax = abs(nx)
        ay = abs(ny)
        az = abs(nz)
        if ax <= ay and ax <= az:
            t = nx
            ex, ey, ez = 1.0 - t * nx, -t * ny, -t * nz
        elif ay <= az:
            t = ny
            ex, ey, ez = -t * nx, 1.0 - t * ny, -t * nz
        else:
            t = nz
            ex, ey, ez = -t * nx, -t * ny, 1.0 - t * nz
        r = math.sqrt(ex * ex + ey * ey + ez * ez)
    ex /= r
    ey /= r
    ez /= r
    fx = ny * ez - nz * ey
    fy = nz * ex - nx * ez
    fz = nx * ey - ny * ex
    return ex, ey, ez, fx, fy, fz


# ---------------------------------------------------------------------------------------------
# geometry helpers (plane coordinates relative to the query: the query is the origin)

@nb.njit(**JIT)
def _outside_all(pu, pv, k):
    """True iff the origin lies outside the convex hull of the k points (pu, pv): some largest
    angular gap of their directions exceeds pi, i.e. some direction d_i has every other d_j
    strictly counterclockwise within (0, pi) of it, or along it. Directions within ~1e-15 rad of
    parallel count as parallel (a contracted cross product of parallel vectors is not exactly 0)."""
    if k < 3:
        return True
    for i in range(k):
        ax = pu[i]
        ay = pv[i]
        good = True
        for j in range(k):
            if j == i:
                continue
            c = ax * pv[j] - ay * pu[j]
            tol = 1e-15 * (abs(ax) + abs(ay)) * (abs(pu[j]) + abs(pv[j]))
            if c > tol:
                continue
            if c >= -tol and ax * pu[j] + ay * pv[j] > 0.0:
                continue
            good = False
            break
        if good:
            return True
    return False


@nb.njit(**JIT)
def _outside_tri(pu, pv, a, b, c):
    """True iff the origin lies outside the triangle of points a, b, c (closed triangle)."""
    c1 = pu[a] * pv[b] - pv[a] * pu[b]
    c2 = pu[b] * pv[c] - pv[b] * pu[c]
    c3 = pu[c] * pv[a] - pv[c] * pu[a]
    inside = (c1 >= 0.0 and c2 >= 0.0 and c3 >= 0.0) or (c1 <= 0.0 and c2 <= 0.0 and c3 <= 0.0)
    return not inside


@nb.njit(**JIT)
def _tri_quality(pu, pv, a, b, c):
    """Triangle quality in [0, 1]: 2 sqrt(3) |cross(b - a, c - a)| / (sum of squared edges)."""
    bx = pu[b] - pu[a]
    by = pv[b] - pv[a]
    cx = pu[c] - pu[a]
    cy = pv[c] - pv[a]
    d = abs(bx * cy - by * cx)
    ss = bx * bx + by * by + cx * cx + cy * cy + (cx - bx) * (cx - bx) + (cy - by) * (cy - by)
    if not (ss > 0.0):
        return 0.0
    return 3.4641016151377544 * d / ss


@nb.njit(**JIT)
def _triangle(pu, pv, k):
    """(ok, a, b, c): the first three candidates, or if they are nearly collinear the best
    triangle among the first min(k, 6); ok False if k < 3 or all are degenerate."""
    if k < 3:
        return False, 0, 1, 2
    q = _tri_quality(pu, pv, 0, 1, 2)
    if q >= TRI_FIRST:
        return True, 0, 1, 2
    best = q
    ba, bb, bc = 0, 1, 2
    m = min(k, 6)
    for a in range(m):
        for b in range(a + 1, m):
            for c in range(b + 1, m):
                q = _tri_quality(pu, pv, a, b, c)
                if q > best:
                    best = q
                    ba, bb, bc = a, b, c
    if best >= TRI_MIN:
        return True, ba, bb, bc
    return False, ba, bb, bc


# ---------------------------------------------------------------------------------------------
# the fits; each returns (ok, su, sv) with s in pixels

@nb.njit(**JIT)
def _barycentric(pu, pv, S, a, b, c):
    """Affine combination of candidates a, b, c reproducing the origin (S2.2.1)."""
    bx = pu[b] - pu[a]
    by = pv[b] - pv[a]
    cx = pu[c] - pu[a]
    cy = pv[c] - pv[a]
    qx = -pu[a]
    qy = -pv[a]
    d = bx * cy - by * cx
    if d == 0.0:
        return False, 0.0, 0.0
    lb = (qx * cy - qy * cx) / d
    lc = (bx * qy - by * qx) / d
    su = S[a, 0] + lb * (S[b, 0] - S[a, 0]) + lc * (S[c, 0] - S[a, 0])
    sv = S[a, 1] + lb * (S[b, 1] - S[a, 1]) + lc * (S[c, 1] - S[a, 1])
    return True, su, sv


@nb.njit(**JIT)
def moebius_coefficients(x1, x2, x3, z1, z2, z3):
    """(a, b, c, d) complex of the Moebius map f(x) = (a x + b) / (c x + d) with f(x_i) = z_i
    (S2.4, Algorithm 1): the normal form taking x1, x2, x3 to 0, 1, infinity, followed by the
    inverse normal form taking 0, 1, infinity to z1, z2, z3."""
    a1 = x2 - x3
    b1 = -(x2 - x3) * x1
    c1 = x2 - x1
    d1 = -(x2 - x1) * x3
    # inverse of [[z2 - z3, -(z2 - z3) z1], [z2 - z1, -(z2 - z1) z3]] up to scale:
    # 0 -> b2 / d2 = z1, infinity -> a2 / c2 = z3, 1 -> (a2 + b2) / (c2 + d2) = z2
    a2 = z3 * (z1 - z2)
    b2 = z1 * (z2 - z3)
    c2 = z1 - z2
    d2 = z2 - z3
    return a2 * a1 + b2 * c1, a2 * b1 + b2 * d1, c2 * a1 + d2 * c1, c2 * b1 + d2 * d1


@nb.njit(**JIT)
def _moebius(pu, pv, S, a, b, c):
    """Moebius map through candidates a, b, c (plane -> image, both as complex numbers, each set
    shifted to its zero centroid, the targets scaled to unit size), evaluated at the origin."""
    z1 = complex(pu[a], pv[a])
    z2 = complex(pu[b], pv[b])
    z3 = complex(pu[c], pv[c])
    zc = (z1 + z2 + z3) / 3.0
    w1 = complex(S[a, 0], S[a, 1])
    w2 = complex(S[b, 0], S[b, 1])
    w3 = complex(S[c, 0], S[c, 1])
    wc = (w1 + w2 + w3) / 3.0
    w1 -= wc
    w2 -= wc
    w3 -= wc
    ws = max(abs(w1), abs(w2), abs(w3))
    if not (ws > 0.0 and ws < np.inf):
        return False, 0.0, 0.0
    w1 /= ws
    w2 /= ws
    w3 /= ws
    if not (abs((w1 - w2) * (w2 - w3) * (w3 - w1)) >= MOEBIUS_DET):
        return False, 0.0, 0.0
    ca, cb, cc, cd = moebius_coefficients(z1 - zc, z2 - zc, z3 - zc, w1, w2, w3)
    x = -zc
    den = cc * x + cd
    if not (abs(den) >= MOEBIUS_POLE * (abs(cc * x) + abs(cd))) or den == 0.0:
        return False, 0.0, 0.0
    f = wc + ws * ((ca * x + cb) / den)
    su = f.real
    sv = f.imag
    if not (math.isfinite(su) and math.isfinite(sv)):
        return False, 0.0, 0.0
    return True, su, sv


@nb.njit(**JIT)
def _mvc(pu, pv, S, k, wt, order):
    """Mean value coordinates (Floater 2003) of the k candidates ordered by angle around the
    origin. ``wt`` (>= k floats) and ``order`` (>= k ints) are scratch."""
    if k < 3:
        return False, 0.0, 0.0
    for i in range(k):
        wt[i] = math.atan2(pv[i], pu[i])
        order[i] = i
    for i in range(1, k):  # insertion sort of order by angle
        j = i
        o = order[i]
        t = wt[o]
        while j > 0 and wt[order[j - 1]] > t:
            order[j] = order[j - 1]
            j -= 1
        order[j] = o
    # tan(a_j / 2) for the angle a_j from vertex order[j] to order[j + 1], counterclockwise
    # (negative past pi): cross / (r r' + dot); stored in wt[j]
    for j in range(k):
        i0 = order[j]
        i1 = order[(j + 1) % k]
        r0 = math.sqrt(pu[i0] * pu[i0] + pv[i0] * pv[i0])
        r1 = math.sqrt(pu[i1] * pu[i1] + pv[i1] * pv[i1])
        cr = pu[i0] * pv[i1] - pv[i0] * pu[i1]
        dt = pu[i0] * pu[i1] + pv[i0] * pv[i1]
        den = r0 * r1 + dt
        if not (den > MVC_EDGE * r0 * r1):
            return False, 0.0, 0.0
        wt[j] = cr / den
    sw = 0.0
    sa = 0.0
    su = 0.0
    sv = 0.0
    prev = wt[k - 1]
    for j in range(k):
        i = order[j]
        r = math.sqrt(pu[i] * pu[i] + pv[i] * pv[i])
        w = (prev + wt[j]) / r
        prev = wt[j]
        sw += w
        sa += abs(w)
        su += w * (S[i, 0] - S[0, 0])
        sv += w * (S[i, 1] - S[0, 1])
    if not (abs(sw) >= MVC_SUM * sa and sa < np.inf):
        return False, 0.0, 0.0
    su = S[0, 0] + su / sw
    sv = S[0, 1] + sv / sw
    if not (math.isfinite(su) and math.isfinite(sv)):
        return False, 0.0, 0.0
    return True, su, sv


@nb.njit(**JIT)
def _mls_weights(pu, pv, k, w):
    """Gaussian MLS weights w_i = exp(-|p_i|^2 / sigma^2), sigma = mean |p_i| (origin = query),
    into ``w``; returns (ok, sigma, weighted centroid u, v, weighted RMS radius about it)."""
    sg = 0.0
    for i in range(k):
        sg += math.sqrt(pu[i] * pu[i] + pv[i] * pv[i])
    sg /= k
    if not (sg > 0.0 and sg < np.inf):
        return False, 0.0, 0.0, 0.0, 0.0
    inv2 = 1.0 / (sg * sg)
    sw = 0.0
    cu = 0.0
    cv = 0.0
    for i in range(k):
        wi = math.exp(-(pu[i] * pu[i] + pv[i] * pv[i]) * inv2)
        w[i] = wi
        sw += wi
        cu += wi * pu[i]
        cv += wi * pv[i]
    cu /= sw
    cv /= sw
    rr = 0.0
    for i in range(k):
        du = pu[i] - cu
        dv = pv[i] - cv
        rr += w[i] * (du * du + dv * dv)
    ell = math.sqrt(rr / sw)
    if not (ell > 0.0 and ell < np.inf):
        return False, sg, cu, cv, 0.0
    return True, sg, cu, cv, ell


@nb.njit(**JIT)
def _basis(phi, x, y, m):
    phi[0] = 1.0
    phi[1] = x
    phi[2] = y
    if m == 6:
        phi[3] = x * x
        phi[4] = x * y
        phi[5] = y * y


@nb.njit(**JIT)
def _spd_inverse(A, m, inv):
    """Inverse of the symmetric positive definite m x m matrix ``A`` (flat, row major; destroyed:
    holds its Cholesky factor afterwards) into ``inv`` (flat); returns the reciprocal 1-norm
    condition number, 0 if A is not positive definite."""
    na = 0.0
    for j in range(m):
        c = 0.0
        for i in range(m):
            c += abs(A[i * m + j])
        na = max(na, c)
    for j in range(m):
        s = A[j * m + j]
        for t in range(j):
            s -= A[j * m + t] * A[j * m + t]
        if not (s > 0.0):
            return 0.0
        d = math.sqrt(s)
        A[j * m + j] = d
        for i in range(j + 1, m):
            s = A[i * m + j]
            for t in range(j):
                s -= A[i * m + t] * A[j * m + t]
            A[i * m + j] = s / d
    ninv = 0.0
    for c in range(m):
        # L y = e_c (y stored in column c of inv), then L^T x = y
        for i in range(m):
            s = 1.0 if i == c else 0.0
            for t in range(i):
                s -= A[i * m + t] * inv[t * m + c]
            inv[i * m + c] = s / A[i * m + i]
        for i in range(m - 1, -1, -1):
            s = inv[i * m + c]
            for t in range(i + 1, m):
                s -= A[t * m + i] * inv[t * m + c]
            inv[i * m + c] = s / A[i * m + i]
        col = 0.0
        for i in range(m):
            col += abs(inv[i * m + c])
        ninv = max(ninv, col)
    if not (ninv < np.inf):
        return 0.0
    return 1.0 / (na * ninv)


@nb.njit(**JIT)
def _mls_linear(pu, pv, S, k, w, cu, cv, ell):
    """The linear (m = 3) case of _mls_solve with scalar accumulators and the 3 x 3 inverse from
    cofactors (the same map and the same conditioning test, about 3x faster)."""
    il = 1.0 / ell
    s0u = S[0, 0]
    s0v = S[0, 1]
    sw = sx = sy = sxx = sxy = syy = 0.0
    bu0 = bu1 = bu2 = bv0 = bv1 = bv2 = 0.0
    for i in range(k):
        x = (pu[i] - cu) * il
        y = (pv[i] - cv) * il
        wi = w[i]
        wx = wi * x
        wy = wi * y
        tu = S[i, 0] - s0u
        tv = S[i, 1] - s0v
        sw += wi
        sx += wx
        sy += wy
        sxx += wx * x
        sxy += wx * y
        syy += wy * y
        bu0 += wi * tu
        bu1 += wx * tu
        bu2 += wy * tu
        bv0 += wi * tv
        bv1 += wx * tv
        bv2 += wy * tv
    c00 = sxx * syy - sxy * sxy
    c01 = sy * sxy - sx * syy
    c02 = sx * sxy - sy * sxx
    c11 = sw * syy - sy * sy
    c12 = sx * sy - sw * sxy
    c22 = sw * sxx - sx * sx
    det = sw * c00 + sx * c01 + sy * c02
    if not (det > 0.0 and det < np.inf):
        return False, 0.0, 0.0
    na = max(abs(sw) + abs(sx) + abs(sy), abs(sx) + abs(sxx) + abs(sxy), abs(sy) + abs(sxy) + abs(syy))
    ni = max(abs(c00) + abs(c01) + abs(c02), abs(c01) + abs(c11) + abs(c12), abs(c02) + abs(c12) + abs(c22))
    if not (det >= RCOND_MIN * na * ni):  # 1 / (|M|_1 |M^-1|_1) with M^-1 = cofactors / det
        return False, 0.0, 0.0
    qx = -cu * il
    qy = -cv * il
    g0 = (c00 + c01 * qx + c02 * qy) / det
    g1 = (c01 + c11 * qx + c12 * qy) / det
    g2 = (c02 + c12 * qx + c22 * qy) / det
    su = s0u + g0 * bu0 + g1 * bu1 + g2 * bu2
    sv = s0v + g0 * bv0 + g1 * bv1 + g2 * bv2
    if not (math.isfinite(su) and math.isfinite(sv)):
        return False, 0.0, 0.0
    return True, su, sv


@nb.njit(**JIT)
def _mls_solve(pu, pv, S, k, w, cu, cv, ell, m, mat):
    """Weighted least squares fit of s with the basis of size m (3 linear, 6 quadratic) in the
    coordinates ((p - c) / ell) about the weighted centroid c, evaluated at the query (origin)."""
    A = mat[0:36]
    inv = mat[36:72]
    phi = mat[72:78]
    bu = mat[78:84]
    bv = mat[84:90]
    for i in range(m * m):
        A[i] = 0.0
    for i in range(m):
        bu[i] = 0.0
        bv[i] = 0.0
    il = 1.0 / ell
    for i in range(k):
        _basis(phi, (pu[i] - cu) * il, (pv[i] - cv) * il, m)
        wi = w[i]
        tu = wi * (S[i, 0] - S[0, 0])
        tv = wi * (S[i, 1] - S[0, 1])
        for r in range(m):
            wr = wi * phi[r]
            bu[r] += tu * phi[r]
            bv[r] += tv * phi[r]
            for c in range(r, m):
                A[r * m + c] += wr * phi[c]
    for r in range(m):
        for c in range(r + 1, m):
            A[c * m + r] = A[r * m + c]
    rc = _spd_inverse(A, m, inv)
    if not (rc >= RCOND_MIN):
        return False, 0.0, 0.0
    _basis(phi, -cu * il, -cv * il, m)
    su = 0.0
    sv = 0.0
    for r in range(m):
        g = 0.0
        for c in range(m):
            g += inv[r * m + c] * phi[c]
        su += g * bu[r]
        sv += g * bv[r]
    su += S[0, 0]
    sv += S[0, 1]
    if not (math.isfinite(su) and math.isfinite(sv)):
        return False, 0.0, 0.0
    return True, su, sv


# ---------------------------------------------------------------------------------------------
# one query

#: A fit is refused (NEAREST instead) when the query lies more than this many standard deviations
#: of the candidates' spread along their minor axis away from their centroid, along that axis: a
#: nearly collinear candidate set (the edge of an anchor region, seen from far beyond it) then
#: amplifies the map's curvature into errors of thousands of pixels. benchmarks/bench_tone_studies.py,
#: linear MLS median error 20-40 px past the edge: 2069 px without the rule, 25 px with it (the
#: nearest anchor's); 10-20 px past it 2.5 px without, 2.9 px at 60 and 15.8 px at 20.
MAX_OFF_AXIS = 60.0


@nb.njit(**JIT)
def _far_off_axis(pu, pv, k):
    """True when the query (the chart origin) is more than MAX_OFF_AXIS minor-axis standard
    deviations of the candidates (pu, pv) from their centroid along the minor axis."""
    cu = cv = 0.0
    for i in range(k):
        cu += pu[i]
        cv += pv[i]
    cu /= k
    cv /= k
    a = b = c = 0.0
    for i in range(k):
        du, dv = pu[i] - cu, pv[i] - cv
        a += du * du
        b += du * dv
        c += dv * dv
    a /= k
    b /= k
    c /= k
    # smaller eigenvalue of [[a, b], [b, c]] and its eigenvector
    tr, det = a + c, a * c - b * b
    lam = 0.5 * tr - math.sqrt(max(0.0, 0.25 * tr * tr - det))
    if abs(b) > 1e-300:
        ex, ey = lam - c, b
    elif a <= c:
        ex, ey = 1.0, 0.0
    else:
        ex, ey = 0.0, 1.0
    ln = math.sqrt(ex * ex + ey * ey)
    if ln == 0.0:
        return False
    d = abs(cu * ex + cv * ey) / ln
    return d > MAX_OFF_AXIS * math.sqrt(max(lam, 0.0))


@nb.njit(**JIT)
def _fit_point(P, S, k, y, n, method, out, pu, pv, wt, order, mat):
    """fit_point with caller-provided scratch: pu, pv, wt (>= k floats), order (>= k ints), mat
    (WORK_MAT floats)."""
    k = min(k, P.shape[0])
    if k <= 0:
        return FIRST_EDGE, True
    e1x, e1y, e1z, e2x, e2y, e2z = chart_axes(P, k, n)
    L = 0.0
    for i in range(k):
        dx = P[i, 0] - y[0]
        dy = P[i, 1] - y[1]
        dz = P[i, 2] - y[2]
        u = dx * e1x + dy * e1y + dz * e1z
        v = dx * e2x + dy * e2y + dz * e2z
        pu[i] = u
        pv[i] = v
        L = max(L, abs(u), abs(v))
    if L > 0.0 and L < np.inf:
        il = 1.0 / L
        for i in range(k):
            pu[i] *= il
            pv[i] *= il
    # nearest candidate and coincidence
    near = 0
    dn = np.inf
    umin = umax = pu[0]
    vmin = vmax = pv[0]
    for i in range(k):
        d = pu[i] * pu[i] + pv[i] * pv[i]
        if d < dn:
            dn = d
            near = i
        umin = min(umin, pu[i])
        umax = max(umax, pu[i])
        vmin = min(vmin, pv[i])
        vmax = max(vmax, pv[i])
    spread2 = (umax - umin) ** 2 + (vmax - vmin) ** 2
    if L == 0.0 or dn <= COINCIDENT_REL * COINCIDENT_REL * spread2:
        out[0] = S[near, 0]
        out[1] = S[near, 1]
        return method, False
    if not (L < np.inf and spread2 >= SPREAD_MIN * SPREAD_MIN):
        out[0] = S[near, 0]
        out[1] = S[near, 1]
        return NEAREST, True
    if method != NEAREST and _far_off_axis(pu, pv, k):
        out[0] = S[near, 0]
        out[1] = S[near, 1]
        return NEAREST, True

    ok = False
    used = method
    su = 0.0
    sv = 0.0
    tri_a = tri_b = tri_c = -1
    tried_linear = False
    tried_tri = False
    tri_ok = False
    if method == MLS_LINEAR or method == MLS_QUADRATIC or method == MLS_MIXED:
        if k >= 3:
            okw, sg, cu, cv, ell = _mls_weights(pu, pv, k, wt)
            if okw:
                if method == MLS_LINEAR:
                    ok, su, sv = _mls_linear(pu, pv, S, k, wt, cu, cv, ell)
                    tried_linear = True
                elif method == MLS_QUADRATIC:
                    if k >= 6:
                        ok, su, sv = _mls_solve(pu, pv, S, k, wt, cu, cv, ell, 6, mat)
                else:
                    okl, lu, lv = _mls_linear(pu, pv, S, k, wt, cu, cv, ell)
                    tried_linear = True
                    if okl:
                        ok = True
                        su = lu
                        sv = lv
                        used = MLS_LINEAR
                        if k >= 6:
                            okq, qu, qv = _mls_solve(pu, pv, S, k, wt, cu, cv, ell, 6, mat)
                            if okq:
                                alpha = math.exp(-(cu * cu + cv * cv) / (sg * sg))
                                su = alpha * qu + (1.0 - alpha) * lu
                                sv = alpha * qv + (1.0 - alpha) * lv
                                used = MLS_MIXED
            else:
                tried_linear = True  # the linear fit has the same weights: it would fail too
        else:
            tried_linear = True
    elif method == BARYCENTRIC or method == MOEBIUS:
        tri_ok, tri_a, tri_b, tri_c = _triangle(pu, pv, k)
        tried_tri = True
        if tri_ok:
            if method == BARYCENTRIC:
                ok, su, sv = _barycentric(pu, pv, S, tri_a, tri_b, tri_c)
            else:
                ok, su, sv = _moebius(pu, pv, S, tri_a, tri_b, tri_c)
    elif method == MVC:
        ok, su, sv = _mvc(pu, pv, S, k, wt, order)

    if method == NEAREST:
        tried_linear = True
        tried_tri = True  # tri_ok stays False: straight to NEAREST
    if not ok and not tried_linear and k >= 3:
        used = MLS_LINEAR
        okw, sg, cu, cv, ell = _mls_weights(pu, pv, k, wt)
        if okw:
            ok, su, sv = _mls_linear(pu, pv, S, k, wt, cu, cv, ell)
    if not ok and k >= 3:
        used = BARYCENTRIC
        if not tried_tri:
            tri_ok, tri_a, tri_b, tri_c = _triangle(pu, pv, k)
        if tri_ok:
            ok, su, sv = _barycentric(pu, pv, S, tri_a, tri_b, tri_c)
    if not (ok and math.isfinite(su) and math.isfinite(sv)):
        used = NEAREST
        su = S[near, 0]
        sv = S[near, 1]
    out[0] = su
    out[1] = sv
    if used == BARYCENTRIC or used == MOEBIUS:
        return used, _outside_tri(pu, pv, tri_a, tri_b, tri_c)
    return used, _outside_all(pu, pv, k)


@nb.njit(**JIT)
def _check_method(method):
    if method < 0 or method >= N_METHODS:
        raise ValueError("tone_fit: method must be one of the codes 0..6")


@nb.njit(**JIT)
def fit_point(P, S, k, y, n, method, out):
    """Image coordinate of the query ``y`` from its ``k`` best candidates.

    P (K, 3) candidate positions (scene units; the first k rows valid, best first), S (K, 2)
    their image coordinates (pixels), y (3,) the query, n (3,) the unit normal of the chart
    plane, method one of MLS_LINEAR..NEAREST (0..6), out (2,) receives s (pixels).
    Returns (used, extrapolated): the code of the fit that produced s after fallbacks, and
    whether the projected query lies outside the convex hull of the projected candidates used
    (the triangle for BARYCENTRIC / MOEBIUS, all k otherwise; always True for k < 3 unless the
    query coincides with a candidate). A query coinciding with a candidate returns that
    candidate's s, used = method, extrapolated False. k = 0 returns (FIRST_EDGE, True) and
    leaves out untouched. s is finite for finite inputs.
    """
    _check_method(method)
    K = max(P.shape[0], 1)
    pu = np.empty(K)
    pv = np.empty(K)
    wt = np.empty(K)
    order = np.empty(K, np.int64)
    mat = np.empty(WORK_MAT)
    return _fit_point(P, S, k, y, n, method, out, pu, pv, wt, order, mat)


BATCH_CHUNK = 256


@nb.njit(parallel=True, **JIT)
def fit_batch(P, S, count, Y, N, method):
    """fit_point over rows: P (n, K, 3), S (n, K, 2), count (n,) valid candidates per row,
    Y (n, 3) queries, N (n, 3) chart normals, method a code 0..6. Returns s (n, 2) float64
    pixels (0 where count = 0), used (n,) int8, extrapolated (n,) bool."""
    _check_method(method)
    n = P.shape[0]
    K = max(P.shape[1], 1)
    s = np.zeros((n, 2))
    used = np.empty(n, np.int8)
    ext = np.empty(n, np.bool_)
    nchunk = (n + BATCH_CHUNK - 1) // BATCH_CHUNK
    for c in nb.prange(nchunk):
        pu = np.empty(K)
        pv = np.empty(K)
        wt = np.empty(K)
        order = np.empty(K, np.int64)
        mat = np.empty(WORK_MAT)
        for r in range(c * BATCH_CHUNK, min(n, (c + 1) * BATCH_CHUNK)):
            u, e = _fit_point(P[r], S[r], count[r], Y[r], N[r], method, s[r], pu, pv, wt, order, mat)
            used[r] = u
            ext[r] = e
    return s, used, ext
