"""Line stencils, stratified auxiliary offsets and sample counts (nlnrc_style.lines.stencil, S1.4, S1.5)."""

from __future__ import annotations

import math
import re

import numpy as np
import pytest

from nlnrc_style.lines.stencil import (
    DiskStencil,
    RadialStencil,
    SquareStencil,
    n_theta_for,
    scaled_pixels,
    stochastic_round,
    stratified_disk,
)


def inverse_concentric(p):
    """Unit-disk points (..., 2) -> unit-square points (..., 2): the inverse Shirley-Chiu map."""
    px, py = p[..., 0], p[..., 1]
    rho = np.hypot(px, py)
    horiz = np.abs(px) > np.abs(py)
    sx = np.where(px < 0, -1.0, 1.0)
    sy = np.where(py < 0, -1.0, 1.0)
    a_h = sx * rho
    b_h = a_h * np.arctan2(sx * py, sx * px) * 4 / np.pi
    b_v = sy * rho
    a_v = b_v * (np.pi / 2 - np.arctan2(sy * py, sy * px)) * 4 / np.pi
    a, b = np.where(horiz, a_h, a_v), np.where(horiz, b_h, b_v)
    return np.stack([(a + 1) / 2, (b + 1) / 2], axis=-1)


GRIDS = {1: (1, 1), 4: (2, 2), 7: (1, 7), 16: (4, 4), 12: (3, 4)}


@pytest.mark.parametrize("n_aux", [1, 4, 7, 16, 12])
def test_stratified_disk_one_sample_per_stratum(n_aux, rng):
    m, radius = 2000, 3.5
    u1 = rng.uniform(0.001, 0.999, (m, n_aux))  # away from cell edges so rounding cannot move a cell
    u2 = rng.uniform(0.001, 0.999, (m, n_aux))
    o = stratified_disk(u1, u2, n_aux, radius)
    assert o.shape == (m, n_aux, 2) and o.dtype == np.float64
    assert np.all(np.hypot(o[..., 0], o[..., 1]) <= radius * (1 + 1e-15))
    rows, cols = GRIDS[n_aux]
    q = inverse_concentric(o / radius)
    col, row = np.floor(q[..., 0] * cols), np.floor(q[..., 1] * rows)
    cell = (row * cols + col).astype(int)
    np.testing.assert_array_equal(cell, np.broadcast_to(np.arange(n_aux), (m, n_aux)))  # sample j in stratum j
    # and the jitter inside the cell is (u1, u2)
    np.testing.assert_allclose(q[..., 0] * cols - col, u1, atol=1e-9)
    np.testing.assert_allclose(q[..., 1] * rows - row, u2, atol=1e-9)


@pytest.mark.parametrize("n_aux", [1, 4, 7, 16])
def test_stratified_disk_is_centred_and_uniform(n_aux, rng):
    m, radius = 200_000 // n_aux, 2.0
    o = stratified_disk(rng.random((m, n_aux)), rng.random((m, n_aux)), n_aux, radius)
    flat = o.reshape(-1, 2)
    se = radius / 2 / math.sqrt(flat.shape[0])  # std of a coordinate of the uniform disk is r / 2
    assert np.all(np.abs(flat.mean(axis=0)) < 5 * se)
    # uniform in area: P(|o| < r / 2) = 1/4 and E|o|^2 = r^2 / 2
    r2 = np.sum(flat**2, axis=1)
    assert abs(np.mean(r2 < radius**2 / 4) - 0.25) < 0.01
    assert abs(r2.mean() - radius**2 / 2) < 0.02 * radius**2


def test_stratified_disk_bad_values():
    u = np.zeros((3, 4))
    with pytest.raises(ValueError, match="radius.*-1"):
        stratified_disk(u, u, 4, -1.0)
    with pytest.raises(ValueError, match="radius.*nan"):
        stratified_disk(u, u, 4, float("nan"))
    with pytest.raises(ValueError, match="n_aux.*0"):
        stratified_disk(u, u, 0, 1.0)
    with pytest.raises(ValueError, match="u1, u2"):
        stratified_disk(u, u, 5, 1.0)
    with pytest.raises(ValueError, match="u1, u2"):
        stratified_disk(u + 1.0, u, 4, 1.0)


# -- stencils ----------------------------------------------------------------------------------
def test_disk_and_square_stencils():
    d = DiskStencil(2.0)
    assert d.bounding_radius == 2.0
    np.testing.assert_array_equal(d.contains(np.array([[0, 0], [2, 0], [1.5, 1.5], [0, -2.0001]])),
                                  [True, True, False, False])
    sq = SquareStencil(1.5)
    assert sq.bounding_radius == pytest.approx(1.5 * math.sqrt(2), rel=1e-15)
    corners = np.array([[1.5, 1.5], [-1.5, 1.5], [1.5, -1.5], [-1.5, -1.5]])
    assert sq.contains(corners).all()  # the corners are inside, on the bounding disk
    np.testing.assert_allclose(np.hypot(corners[:, 0], corners[:, 1]), sq.bounding_radius)
    np.testing.assert_array_equal(sq.contains(np.array([[1.6, 0], [0, -1.6], [1.2, 1.2], [1.49, -1.49]])),
                                  [False, False, True, True])
    # shapes: (..., 2) -> (...)
    assert d.contains(np.zeros((3, 4, 2))).shape == (3, 4)
    with pytest.raises(ValueError, match="offsets"):
        d.contains(np.zeros((3, 3)))


def test_stencils_symmetric_and_bounded(rng):
    o = rng.uniform(-4, 4, (20000, 2))
    for st in (DiskStencil(2.5), SquareStencil(1.7), RadialStencil(3.0, [(0, 1), (0.4, 1), (0.6, 0), (0.8, 0),
                                                                         (0.9, 1), (1.0, 0.2)])):
        inside = st.contains(o)
        np.testing.assert_array_equal(inside, st.contains(-o))  # o -> -o symmetry
        assert inside.any()
        assert np.hypot(o[inside, 0], o[inside, 1]).max() <= st.bounding_radius


def test_radial_profile():
    # weight 1 up to 0.25 R, linear down to 0 at 0.75 R: inside where w >= 0.5, i.e. up to 0.5 R
    st = RadialStencil(4.0, [(0.0, 1.0), (0.25, 1.0), (0.75, 0.0)])
    assert st.bounding_radius == pytest.approx(2.0, rel=1e-14)
    r = np.array([0.0, 1.0, 1.99, 2.01, 3.0, 3.9, 5.0])
    np.testing.assert_array_equal(st.contains(np.stack([r, 0 * r], -1)), [1, 1, 1, 0, 0, 0, 0])
    np.testing.assert_allclose(st.weight(np.array([[0.0, 2.0]])), [0.5])
    # A ring: outside near the centre, held at the last knot up to the radius, nothing beyond it.
    ring = RadialStencil(2.0, [(0.5, 0.0), (0.6, 1.0)])
    assert ring.bounding_radius == 2.0
    r = np.array([0.0, 0.9, 1.3, 1.99, 2.0, 2.01])
    np.testing.assert_array_equal(ring.contains(np.stack([0 * r, r], -1)), [0, 0, 1, 1, 1, 0])
    # A full profile is the disk of the same radius.
    pts = np.random.default_rng(5).uniform(-3, 3, (5000, 2))
    np.testing.assert_array_equal(RadialStencil(2.0, [(0.0, 1.0)]).contains(pts), DiskStencil(2.0).contains(pts))


@pytest.mark.parametrize("make,param,value", [
    (lambda: DiskStencil(0.0), "radius", "0.0"),
    (lambda: DiskStencil(-2), "radius", "-2"),
    (lambda: DiskStencil(float("nan")), "radius", "nan"),
    (lambda: DiskStencil("big"), "radius", "big"),
    (lambda: SquareStencil(-0.5), "half_width", "-0.5"),
    (lambda: SquareStencil(float("inf")), "half_width", "inf"),
    (lambda: RadialStencil(-1.0, [(0, 1)]), "radius", "-1.0"),
    (lambda: RadialStencil(1.0, []), "profile", r"\[\]"),
    (lambda: RadialStencil(1.0, [(0.5, 1), (0.2, 1)]), "profile radii", "0.5, 0.2"),
    (lambda: RadialStencil(1.0, [(0.2, 1), (0.2, 0)]), "profile radii", "0.2, 0.2"),
    (lambda: RadialStencil(1.0, [(-0.1, 1)]), "profile radii", "-0.1"),
    (lambda: RadialStencil(1.0, [(0.0, 1), (1.5, 1)]), "profile radii", "1.5"),
    (lambda: RadialStencil(1.0, [(0.0, 1.2)]), "profile weights", "1.2"),
    (lambda: RadialStencil(1.0, [(0.0, float("nan"))]), "profile", "nan"),
    (lambda: RadialStencil(1.0, [(0.0, 0.4), (1.0, 0.1)]), "profile", "0.5"),
    (lambda: RadialStencil(1.0, [(0.0, 1.0, 2.0)]), "profile", "pairs"),
])
def test_bad_stencil_values_raise(make, param, value):
    with pytest.raises(ValueError, match=param) as err:
        make()
    msg = str(err.value)
    assert "\n" not in msg
    assert re.search(value, msg), msg


# -- sizes and sample counts -------------------------------------------------------------------
def test_scaled_pixels():
    assert scaled_pixels(3.0, 1024) == 3.0
    assert scaled_pixels(3.0, 1024, 512) == 6.0
    assert scaled_pixels(2.0, 256, 1024) == 0.5
    np.testing.assert_allclose(scaled_pixels(np.array([1.0, 2.0]), 300, 600), [0.5, 1.0])
    with pytest.raises(ValueError, match="reference_width"):
        scaled_pixels(1.0, 100, 0)


@pytest.mark.parametrize("w", [0.01, 0.3, 0.5, 0.99])
@pytest.mark.parametrize("M", [0.05, 0.5, 0.9, 0.999])
def test_n_theta_for_solves_M_to_the_n(w, M):
    n = n_theta_for(w, M, n_max=1e9)
    assert n > 0
    assert M**n == pytest.approx(w, rel=1e-12)


def test_n_theta_for_limits_and_bad_values():
    assert n_theta_for(0.5, 1.0) == 1024.0 and n_theta_for(0.5, 1.5, n_max=64) == 64.0
    assert n_theta_for(0.5, 0.0) == 1.0 and n_theta_for(0.5, -0.1) == 1.0
    assert n_theta_for(0.5, 0.9999999, n_max=100) == 100.0  # capped
    for w in (0.0, 1.0, -0.2, 1.5, float("nan")):
        with pytest.raises(ValueError, match="w_theta"):
            n_theta_for(w, 0.5)
    with pytest.raises(ValueError, match="M_theta"):
        n_theta_for(0.5, float("nan"))


@pytest.mark.parametrize("n", [0.0, 0.3, 1.0, 2.75, 7.5])
def test_stochastic_round_is_unbiased(n, rng):
    u = rng.random(400_000)
    r = stochastic_round(n, u)
    assert r.dtype == np.int64 and set(np.unique(r)) <= {math.floor(n), math.floor(n) + 1}
    frac = n - math.floor(n)
    se = math.sqrt(frac * (1 - frac) / u.size) + 1e-12
    assert abs(r.mean() - n) < 5 * se + 1e-12


def test_stochastic_round_arrays_and_bad_values(rng):
    n = np.array([[0.5], [3.25]])
    r = stochastic_round(n, rng.random((2, 100_000)))
    assert r.shape == (2, 100_000)
    np.testing.assert_allclose(r.mean(axis=1), [0.5, 3.25], atol=0.01)
    np.testing.assert_array_equal(stochastic_round(2.5, np.array([0.0, 0.49, 0.5, 0.99])), [3, 3, 2, 2])
    with pytest.raises(ValueError, match="n must be finite"):
        stochastic_round(float("inf"), np.zeros(2))
