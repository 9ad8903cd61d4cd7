"""Estimators of g(E[X]) on synthetic inputs: unbiasedness and the 1/N bias of direct application."""

import math

import numpy as np
import pytest

from nlnrc_style import rng as R
from nlnrc_style.styles import make_style
from nlnrc_style.styles.estimators import Chebyshev, Compose, Direct, Mean, PowerSeries, Product, Sum

N_NODES = 100000


def run(est, sampler, n=N_NODES, seed=0):
    """Feed i.i.d. samples to n independent nodes; returns the n estimates (n, 3)."""
    gen = np.random.default_rng(seed)
    keys = R.path_keys(seed, np.arange(n), np.zeros(n, dtype=np.int64))
    st = est.begin(n, keys)
    counts = est.counts(st)
    j = 0
    while True:
        sel = np.nonzero(counts > j)[0]
        if not len(sel):
            break
        est.push(st, j, sampler(gen, len(sel)), sel)
        j += 1
    return est.finish(st, None)


def assert_unbiased(y, target, z=4.5):
    m = y.mean(axis=0)
    se = y.std(axis=0, ddof=1) / math.sqrt(len(y))
    assert np.all(np.abs(m - target) < z * se + 1e-12), (m, target, se)
    return m, se


def uniform(lo, hi):
    return lambda gen, m: gen.uniform(lo, hi, (m, 3))


def test_chebyshev_is_unbiased_for_its_fit():
    td = make_style({"type": "tiedye", "frequency": 0.3}, "s")
    est = Chebyshev(td.scalar, 10, -1.0, 4.0, 12)
    y = run(est, uniform(0.0, 1.6))
    assert_unbiased(y, est.approx(np.array(0.8)))
    assert abs(est.approx(np.array(0.8)) - td.scalar(np.array(0.8))) < 1e-4  # the fit is good


def test_chebyshev_needs_enough_samples():
    with pytest.raises(ValueError, match="at least 8 samples"):
        Chebyshev(np.sin, 8, 0.0, 1.0, 4)


def test_power_series_is_unbiased_for_gamma():
    g = make_style({"type": "gamma", "gamma": 2.2}, "s")
    y = run(PowerSeries(g.taylor, q=0.6, oversample=2, pilot=2, floor=0.05), uniform(0.3, 0.7))
    assert_unbiased(y, 0.5 ** (1 / 2.2))


def test_direct_application_bias_shrinks_like_one_over_n():
    """For g(x) = x^2, E[g(mean)] - g(mu) = Var / N exactly."""
    sq = make_style({"type": "gamma", "gamma": 0.5}, "s")  # x^2
    var = (1.0 - 0.0) ** 2 / 12.0
    biases = []
    for n in (1, 2, 4, 8):
        y = run(Direct(n, sq), uniform(0.0, 1.0), seed=n)
        m, se = assert_unbiased(y, 0.25 + var / n)
        biases.append(m.mean() - 0.25)
    b = np.array(biases)
    assert np.all(np.diff(b) < 0)
    assert np.allclose(b * np.array([1, 2, 4, 8]), var, rtol=0.05)


def test_sum_product_and_composition_rules():
    a = uniform(0.0, 1.0)  # mean 0.5
    assert_unbiased(run(Sum(Mean(3), Mean(5)), a), 1.0)
    assert_unbiased(run(Product(Mean(2), Mean(3)), a), 0.25)
    # Shared samples would bias a product: mean * mean of the same samples has E = mu^2 + var/n.
    sq = Chebyshev(lambda x: x * x, 2, 0.0, 1.0, 2)
    assert_unbiased(run(Compose(sq, lambda: Mean(2), 2), a), 0.25)
    assert_unbiased(run(Product(Chebyshev(lambda x: x * x, 2, 0, 1, 2), Mean(1)), a), 0.125)


def test_estimator_state_does_not_grow_with_samples():
    for n in (6, 64):
        est = Chebyshev(np.cos, 6, 0.0, 2.0, n)
        st = est.begin(10, R.path_keys(0, np.arange(10), np.zeros(10, dtype=np.int64)))
        sizes = sum(v.nbytes for v in st.values() if isinstance(v, np.ndarray))
        assert sizes == 10 * (7 * 3 + 1 + 3 + 3) * 8


def test_running_mean_and_inner_variance_match_the_samples():
    """Mean's state after samples pushed to varying subsets of nodes equals numpy's mean and
    unbiased variance (averaged over channels) of each node's own samples."""
    from nlnrc_style.styles.estimators import inner_variance

    g = np.random.default_rng(3)
    n, n_samples = 50, 9
    est = Mean(n_samples)
    st = est.begin(n, np.arange(n, dtype=np.uint64))
    seen = [[] for _ in range(n)]
    for j in range(n_samples):
        sel = np.sort(g.choice(n, size=g.integers(1, n + 1), replace=False))
        x = g.normal(2.0, 3.0, size=(len(sel), 3))
        est.push(st, j, x, sel)
        for i, row in zip(sel, x, strict=True):
            seen[i].append(row)
    mean = est.finish(st)
    var = inner_variance(st)
    for i in range(n):
        s = np.array(seen[i])
        assert np.allclose(mean[i], s.mean(axis=0), rtol=1e-12, atol=1e-12)
        expect = s.var(axis=0, ddof=1).mean() if len(s) > 1 else 0.0
        assert np.isclose(var[i], expect, rtol=1e-10, atol=1e-12)


def test_chebyshev_is_unbiased_far_from_the_centre_of_its_interval():
    """Samples near the top of [lo, hi] (mean 3.4 on [-1, 4]): the powers of the normalised mean
    are still estimated without bias (a shift or scale slip in t shows up here, not at the centre)."""
    est = Chebyshev(np.sin, 8, -1.0, 4.0, 8)
    y = run(est, uniform(3.0, 3.8), n=50000)
    assert_unbiased(y, est.approx(np.array(3.4)))
    assert abs(est.approx(np.array(3.4)) - np.sin(3.4)) < 1e-3
    low = run(est, uniform(-0.9, -0.5), n=50000, seed=1)  # and near the bottom
    assert_unbiased(low, est.approx(np.array(-0.7)))


def _zero_or_two(gen, m):
    """0 with probability 0.6, else 2 (plus jitter): two pilot samples are both 0 one time in
    three, so the pilot b sits far below the mean 0.85 and |mu - b| > b."""
    return np.where(gen.uniform(size=(m, 1)) < 0.4, 2.0, 0.0) + gen.uniform(0.0, 0.1, (m, 3))


def test_power_series_is_guarded_where_the_pilot_is_below_the_radius_of_convergence():
    g = make_style({"type": "gamma", "gamma": 2.2}, "s")
    truth = 0.85 ** (1 / 2.2)
    est = PowerSeries(g.taylor, q=0.6, oversample=2, pilot=2, floor=0.05, fallback=g.scalar)
    y = run(est, _zero_or_two, n=20000)
    assert np.all(np.isfinite(y)) and np.abs(y).max() < 10.0  # unguarded: |y| up to 1e20
    assert est.last_fallbacks > 0.2 * len(y)
    # The fallback is direct application on few samples of a bimodal variable: biased low, bounded.
    assert np.all(np.abs(y.mean(axis=0) - truth) < 0.1)
    # Inside the radius the guard stays out of the way: still unbiased.
    ok = PowerSeries(g.taylor, q=0.6, oversample=2, pilot=2, floor=0.05, fallback=g.scalar)
    assert_unbiased(run(ok, uniform(0.3, 0.7), n=30000), 0.5 ** (1 / 2.2))
    assert ok.last_fallbacks < 0.01 * 30000


def test_path_tree_power_series_uses_the_guard():
    from conftest import camera

    from nlnrc_style.integrators import PathTreeIntegrator
    from nlnrc_style.run_config import ExactConfig
    from nlnrc_style.scene.loader import load_scene_dict
    from nlnrc_style.styles.binding import BindingSpec, StyleSet
    from nlnrc_style.tracing import EmbreeTracer

    s = load_scene_dict({"type": "scene", "sensor": camera([0, 0, 0], [0, 0, -1], w=2, h=2), "box": {"type": "cube"}})
    ss = StyleSet(s, {"g": make_style({"type": "gamma", "indirect_scale": 2.0}, "g", "g")},
                  [BindingSpec("g", shape="box")], None)
    it = PathTreeIntegrator(s, EmbreeTracer(s), ss, ExactConfig(estimator="power_series"))
    est = it.estimator(0, 1)
    assert est.fallback is not None and est.radius == 0.9
    assert np.isclose(est.fallback(np.array(3.0)), 2.0 * 1.5 ** (1 / 2.2))  # the depth-scaled map
