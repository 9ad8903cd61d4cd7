"""Local inversion fits of image-space tone (nlnrc_style.kernels.tone_fit)."""

from __future__ import annotations

import numpy as np
import pytest

from nlnrc_style.kernels import tone_fit as tf

FITS = (tf.MLS_LINEAR, tf.MLS_QUADRATIC, tf.MLS_MIXED, tf.BARYCENTRIC, tf.MOEBIUS, tf.MVC, tf.NEAREST)


def fit(P, S, k, y, n, method):
    out = np.full(2, -12345.0)
    used, ext = tf.fit_point(np.ascontiguousarray(P, float), np.ascontiguousarray(S, float), int(k),
                             np.asarray(y, float), np.asarray(n, float), int(method), out)
    return out, int(used), bool(ext)


def frame(rng):
    """A random right-handed orthonormal frame (u, v, m), m = u x v."""
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    u, v = q[:, 0], q[:, 1]
    return u, v, np.cross(u, v)


def plane_points(rng, k, scale=1.0):
    """k candidates on a random plane: 2D coordinates p (k, 2), positions x (k, 3), the map from
    2D to 3D, and the plane's frame."""
    u, v, m = frame(rng)
    origin = rng.normal(size=3) * 3.0 * scale
    p = rng.uniform(-1.0, 1.0, size=(k, 2)) * scale

    def to3(q):
        q = np.atleast_2d(q)
        return origin + q[:, :1] * u + q[:, 1:2] * v

    return p, to3(p), to3, (u, v, m)


def tilted_normal(rng, u, v, m, tilt=0.5):
    """A chart normal away from the plane normal m (the projection is then a general affine map)."""
    t = rng.normal(size=2)
    n = m + tilt * (t[0] * u + t[1] * v) / np.linalg.norm(t)
    return n / np.linalg.norm(n)


def inside_and_outside(rng, p, scale):
    """A query inside the hull of p (a convex combination) and one outside (beyond the box)."""
    w = rng.dirichlet(np.ones(len(p)))
    a = rng.uniform(0, 2 * np.pi)
    return [w @ p, 2.5 * scale * np.array([np.cos(a), np.sin(a)])]


@pytest.mark.parametrize("method", [tf.MLS_LINEAR, tf.MLS_QUADRATIC, tf.MLS_MIXED, tf.BARYCENTRIC, tf.MVC])
def test_affine_map_reproduced(method):
    """s = A p + b on a random plane, seen through a tilted chart, is reproduced at queries inside
    and outside the hull (MVC: inside and outside, its signed-angle form has linear precision)."""
    rng = np.random.default_rng(10 + method)
    for trial in range(20):
        k = (6, 8, 16)[trial % 3]
        p, x, to3, (u, v, m) = plane_points(rng, k)
        A = rng.normal(size=(2, 2)) * 300.0
        b = rng.uniform(0, 1000, size=2)
        S = p @ A.T + b
        n = tilted_normal(rng, u, v, m)
        for q in inside_and_outside(rng, p, 1.0):
            out, used, _ = fit(x, S, k, to3(q)[0], n, method)
            assert used == method
            np.testing.assert_allclose(out, A @ q + b, rtol=0, atol=1e-9 * np.abs(S).max())


def test_quadratic_map_reproduced():
    rng = np.random.default_rng(3)
    for trial in range(20):
        k = (6, 8, 16)[trial % 3]
        p, x, to3, (u, v, m) = plane_points(rng, k)
        C = rng.normal(size=(2, 6)) * 100.0

        def g(p, C=C):
            p = np.atleast_2d(p)
            X, Y = p[:, 0], p[:, 1]
            return np.stack([np.ones_like(X), X, Y, X * X, X * Y, Y * Y], 1) @ C.T

        S = g(p)
        n = tilted_normal(rng, u, v, m)
        for q in inside_and_outside(rng, p, 1.0):
            want = g(q)[0]
            out, used, _ = fit(x, S, k, to3(q)[0], n, tf.MLS_QUADRATIC)
            assert used == tf.MLS_QUADRATIC
            np.testing.assert_allclose(out, want, rtol=0, atol=1e-9 * np.abs(S).max())
        # the linear fit (and so the mixed one) does not reproduce it (the assertions above can fail)
        q = inside_and_outside(rng, p, 1.0)[1]
        out, used, _ = fit(x, S, k, to3(q)[0], n, tf.MLS_LINEAR)
        assert used == tf.MLS_LINEAR and np.abs(out - g(q)[0]).max() > 1e-3 * np.abs(S).max()


@pytest.mark.parametrize("method", FITS)
def test_anchors_interpolated(method):
    """A query at a candidate returns its s exactly (not inside the hull counts as interpolation),
    for a non-planar candidate set."""
    rng = np.random.default_rng(20 + method)
    k = 8
    x = rng.normal(size=(k, 3))
    S = rng.uniform(0, 1000, size=(k, 2))
    n = rng.normal(size=3)
    n /= np.linalg.norm(n)
    for j in range(k):
        out, used, ext = fit(x, S, k, x[j], n, method)
        assert used == method and not ext
        assert np.array_equal(out, S[j])


@pytest.mark.parametrize("method", [tf.BARYCENTRIC, tf.MOEBIUS, tf.MVC])
def test_interpolating_fits_continuous_at_anchors(method):
    """Off the coincidence tolerance, the interpolating fits still tend to the anchor's s."""
    rng = np.random.default_rng(30 + method)
    p, x, to3, (u, v, m) = plane_points(rng, 8)
    S = rng.uniform(0, 1000, size=(8, 2))
    for eps in (1e-5, 1e-7):
        y = x[0] + eps * (u + 0.3 * v)
        out, used, _ = fit(x, S, 8, y, m, method)
        assert used == method
        assert np.abs(out - S[0]).max() < 1e5 * eps


def test_moebius_coefficients_map_three_points():
    """The composed Algorithm 1 map takes x_i to z_i (the normal form's inverse is written so that
    0, 1, infinity go to z1, z2, z3)."""
    rng = np.random.default_rng(4)
    for _ in range(50):
        x = rng.normal(size=3) + 1j * rng.normal(size=3)
        z = rng.normal(size=3) + 1j * rng.normal(size=3)
        a, b, c, d = tf.moebius_coefficients(x[0], x[1], x[2], z[0], z[1], z[2])
        f = (a * x + b) / (c * x + d)
        np.testing.assert_allclose(f, z, rtol=1e-11, atol=1e-11)


def test_moebius_reproduces_a_moebius_map():
    """Candidates on a rotated plane seen along its own (right-handed) normal: the chart is a
    similarity of the plane coordinates, so a Moebius map s = g(p) is reproduced at a fourth point."""
    rng = np.random.default_rng(5)
    done = 0
    while done < 20:
        k = (3, 5, 8)[done % 3]
        p, x, to3, (u, v, m) = plane_points(rng, k)
        a, b, c, d = rng.normal(size=4) + 1j * rng.normal(size=4)
        if abs(d / c) < 3.0:  # keep the pole away from the data
            continue
        S = np.empty((k, 2))

        def g(q, a=a, b=b, c=c, d=d):
            zq = q[0] + 1j * q[1]
            w = 500.0 * (a * zq + b) / (c * zq + d)
            return np.array([w.real, w.imag])

        for i in range(k):
            S[i] = g(p[i])
        q = rng.uniform(-1.5, 1.5, size=2)
        out, used, _ = fit(x, S, k, to3(q)[0], m, tf.MOEBIUS)
        if used != tf.MOEBIUS:  # a nearly collinear first triangle: fine, but not this test
            assert used in (tf.MLS_LINEAR, tf.BARYCENTRIC)
            continue
        np.testing.assert_allclose(out, g(q), rtol=0, atol=1e-9 * np.abs(S).max())
        done += 1


def line_points(rng, k):
    o, d = rng.normal(size=3), rng.normal(size=3)
    t = rng.uniform(-1, 1, size=k)
    return o + t[:, None] * d, o, d


@pytest.mark.parametrize("method", FITS)
def test_collinear_falls_back_to_nearest(method):
    """Collinear candidates: no 2D fit is defined; every method reports NEAREST and returns the s of
    the candidate nearest in the plane, for queries off the line and on it (between candidates)."""
    rng = np.random.default_rng(40 + method)
    k = 8
    x, o, d = line_points(rng, k)
    S = rng.uniform(0, 1000, size=(k, 2))
    n = np.cross(d, rng.normal(size=3))
    n /= np.linalg.norm(n)
    side = np.cross(n, d)
    for y in (o + 0.37 * d + 0.2 * side, o + 0.1234 * d):
        out, used, ext = fit(x, S, k, y, n, method)
        assert used == tf.NEAREST
        j = np.argmin(np.linalg.norm(x - y, axis=1))  # n is perpendicular to the line: plane distance
        assert np.array_equal(out, S[j])


@pytest.mark.parametrize("method", FITS)
def test_duplicated_candidates(method):
    rng = np.random.default_rng(50 + method)
    x = np.tile(rng.normal(size=3), (5, 1))
    S = rng.uniform(0, 1000, size=(5, 2))
    n = np.array([0.0, 0.0, 1.0])
    out, used, ext = fit(x, S, 5, x[0] + np.array([0.1, -0.2, 0.3]), n, method)
    assert used == tf.NEAREST and ext and np.array_equal(out, S[0])
    out, used, ext = fit(x, S, 5, x[0], n, method)  # at the point: coincident with all, the first wins
    assert used == method and not ext and np.array_equal(out, S[0])
    # duplicates up to rounding (1e-15 relative): the differences are noise, not a shape to fit
    xn = x * (1.0 + 1e-15 * rng.normal(size=x.shape))
    out, used, ext = fit(xn, S, 5, x[0] + np.array([0.1, -0.2, 0.3]), n, method)
    assert used == tf.NEAREST and ext


@pytest.mark.parametrize("method", FITS)
def test_few_candidates(method):
    rng = np.random.default_rng(60 + method)
    x = rng.normal(size=(4, 3))
    S = rng.uniform(0, 1000, size=(4, 2))
    n = np.array([0.0, 0.0, 1.0])
    y = np.array([0.05, 0.02, 0.0])
    for k in (1, 2):
        out, used, ext = fit(x, S, k, y, n, method)
        j = np.argmin(np.linalg.norm((x[:k] - y)[:, :2], axis=1))
        assert used == tf.NEAREST and ext and np.array_equal(out, S[j])
    out = np.full(2, 7.0)
    used, ext = tf.fit_point(x, S, 0, y, n, method, out)
    assert used == tf.FIRST_EDGE and np.array_equal(out, [7.0, 7.0])


@pytest.mark.parametrize("scale", [1e-6, 1e6])
@pytest.mark.parametrize("method", [tf.MLS_LINEAR, tf.MLS_QUADRATIC, tf.BARYCENTRIC, tf.MVC])
def test_scale_invariant(scale, method):
    """Candidates spread over 1e-6 or 1e6 scene units (and placed as far from the origin): the affine
    map in units of the spread is reproduced by the asked fit."""
    rng = np.random.default_rng(7)
    for _ in range(5):
        p, x, to3, (u, v, m) = plane_points(rng, 8, scale)
        A = rng.normal(size=(2, 2)) * 300.0 / scale
        b = rng.uniform(0, 1000, size=2)
        S = p @ A.T + b
        n = tilted_normal(rng, u, v, m)
        for q in inside_and_outside(rng, p, scale):
            out, used, _ = fit(x, S, 8, to3(q)[0], n, method)
            assert used == method
            np.testing.assert_allclose(out, A @ q + b, rtol=0, atol=1e-8 * np.abs(S).max())


def test_grazing_chart():
    """Chart normal (almost) in the candidates' plane: the projected candidates are squashed to
    (nearly) a line. A 1e-3 tilt still fits (rcond ~ 1e-6); at 1e-9 or exactly in-plane nothing is
    conditioned enough and NEAREST is reported; the output is finite either way."""
    rng = np.random.default_rng(8)
    for _ in range(10):
        p, x, to3, (u, v, m) = plane_points(rng, 8)
        A = rng.normal(size=(2, 2)) * 300.0
        b = rng.uniform(0, 1000, size=2)
        S = p @ A.T + b
        q = 0.5 * (p[0] + p[1])
        y = to3(q)[0]
        out, used, _ = fit(x, S, 8, y, u + 1e-3 * m, tf.MLS_LINEAR)
        assert used == tf.MLS_LINEAR
        np.testing.assert_allclose(out, A @ q + b, rtol=0, atol=1e-6 * np.abs(S).max())
        for n in (u + 1e-9 * m, u):
            for method in FITS:
                out, used, _ = fit(x, S, 8, y, n / np.linalg.norm(n), method)
                assert np.isfinite(out).all()
                assert used == tf.NEAREST


def test_extrapolated_flag_square():
    x = np.array([[1.0, 1, 0], [-1, 1, 0], [-1, -1, 0], [1, -1, 0]])
    S = x[:, :2] * 10 + 50
    n = np.array([0.0, 0.0, 1.0])
    inside, outside = np.array([0.3, -0.2, 0.0]), np.array([1.5, 0.0, 0.0])
    for method in (tf.MLS_LINEAR, tf.MVC, tf.NEAREST, tf.MLS_MIXED):
        assert fit(x, S, 4, inside, n, method)[2] is False
        assert fit(x, S, 4, outside, n, method)[2] is True
        assert fit(x, S, 4, np.array([0.0, 1.0 - 1e-9, 0.0]), n, method)[2] is False
        assert fit(x, S, 4, np.array([0.0, 1.0 + 1e-9, 0.0]), n, method)[2] is True
    # the triangle fits flag the hull of their triangle (the first three: y >= x)
    for method in (tf.BARYCENTRIC, tf.MOEBIUS):
        assert fit(x, S, 4, np.array([-0.3, 0.2, 0.0]), n, method)[2] is False
        assert fit(x, S, 4, inside, n, method)[2] is True
        assert fit(x, S, 4, outside, n, method)[2] is True


def random_rows(rng, n, K):
    """Rows of mixed difficulty: random clouds, planar sets, collinear and duplicated candidates,
    scales 1e-6 .. 1e6, count 0 .. K."""
    P = np.empty((n, K, 3))
    S = rng.uniform(0, 1000, size=(n, K, 2))
    Y = np.empty((n, 3))
    N = rng.normal(size=(n, 3))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    count = rng.integers(0, K + 1, size=n)
    for r in range(n):
        scale = 10.0 ** rng.uniform(-6, 6)
        kind = r % 4
        c = rng.normal(size=3) * scale
        if kind == 0:
            P[r] = c + rng.normal(size=(K, 3)) * scale
        elif kind == 1:
            P[r] = c + rng.normal(size=(K, 2)) @ rng.normal(size=(2, 3)) * scale
        elif kind == 2:
            P[r] = c + rng.normal(size=(K, 1)) * rng.normal(size=3) * scale
        else:
            P[r] = c
        Y[r] = c + rng.normal(size=3) * scale * 2
        if r % 7 == 0:
            Y[r] = P[r, 0]
    return P, S, count, Y, N


@pytest.mark.parametrize("method", FITS)
def test_batch_matches_point_and_is_finite(method):
    rng = np.random.default_rng(90 + method)
    P, S, count, Y, N = random_rows(rng, 300, 12)
    s, used, ext = tf.fit_batch(P, S, count, Y, N, method)
    assert s.shape == (300, 2) and used.dtype == np.int8 and ext.dtype == np.bool_
    assert np.isfinite(s).all()
    for r in range(300):
        out = np.zeros(2)
        u, e = tf.fit_point(P[r], S[r], int(count[r]), Y[r], N[r], method, out)
        assert (u, e) == (used[r], ext[r])
        np.testing.assert_allclose(s[r], out, rtol=1e-12, atol=1e-9)
    assert (used[count == 0] == tf.FIRST_EDGE).all() and (s[count == 0] == 0).all()
    assert set(np.unique(used)) <= set(range(7)) | {tf.FIRST_EDGE}


def test_method_table_and_bad_method():
    assert tf.METHOD_NAMES[tf.MLS_MIXED] == "mls_mixed" and tf.METHOD_NAMES[tf.FIRST_EDGE] == "first_edge"
    assert len(tf.METHOD_NAMES) == 9
    with pytest.raises(ValueError):
        tf.fit_point(np.zeros((3, 3)), np.zeros((3, 2)), 3, np.zeros(3), np.ones(3), 7, np.zeros(2))


def test_linear_fast_path_matches_generic_solve():
    """The scalar 3 x 3 linear MLS equals the generic normal-equation solve with m = 3, and both
    reject the same collinear set."""
    rng = np.random.default_rng(11)
    mat = np.empty(tf.WORK_MAT)
    for trial in range(50):
        k = int(rng.integers(3, 17))
        pu, pv = rng.normal(size=k), rng.normal(size=k)
        if trial % 10 == 0:
            pv = 0.3 * pu + 0.1  # collinear
        S = rng.uniform(0, 1000, size=(k, 2))
        w = np.empty(k)
        ok, _, cu, cv, ell = tf._mls_weights(pu, pv, k, w)
        assert ok
        a = tf._mls_linear(pu, pv, S, k, w, cu, cv, ell)
        b = tf._mls_solve(pu, pv, S, k, w, cu, cv, ell, 3, mat)
        assert a[0] == b[0] == (trial % 10 != 0)
        np.testing.assert_allclose(a[1:], b[1:], rtol=1e-10, atol=1e-9)
