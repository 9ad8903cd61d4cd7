import numpy as np

from nlnrc_style import rng
from nlnrc_style.kernels.rng_kernels import uniform_batch


def test_numpy_and_compiled_streams_are_bit_identical():
    keys = rng.path_keys(7, np.arange(1000), np.arange(1000) % 13)
    for dim in (0, 1, 5, 37, 1000):
        assert np.array_equal(rng.uniform(keys, dim), uniform_batch(keys, dim))


def test_keys_depend_on_seed_pixel_and_sample():
    p = np.arange(4096)
    a = rng.path_keys(0, p, np.zeros_like(p))
    assert len(np.unique(a)) == len(a)
    assert not np.any(a == rng.path_keys(1, p, np.zeros_like(p)))
    assert not np.any(a == rng.path_keys(0, p, np.ones_like(p)))
    assert np.array_equal(a, rng.path_keys(0, p, np.zeros_like(p)))  # pure function


def test_uniform_is_uniform_and_dimensions_are_uncorrelated():
    keys = rng.path_keys(3, np.arange(200000), np.zeros(200000, dtype=np.int64))
    u0 = rng.uniform(keys, 0)
    u1 = rng.uniform(keys, 1)
    assert u0.min() >= 0.0 and u0.max() < 1.0
    hist = np.histogram(u0, bins=20, range=(0, 1))[0]
    expected = len(u0) / 20
    chi2 = np.sum((hist - expected) ** 2 / expected)
    assert chi2 < 45.0  # 19 dof, p ~ 1e-3
    assert abs(np.corrcoef(u0, u1)[0, 1]) < 0.01
    assert abs(u0.mean() - 0.5) < 0.005


def test_child_keys_are_distinct_streams():
    k = rng.path_keys(0, np.arange(100), np.zeros(100, dtype=np.int64))
    c0 = rng.child_key(k, 0)
    c1 = rng.child_key(k, 1)
    assert not np.any(c0 == c1) and not np.any(c0 == k)
    assert np.array_equal(c0, rng.child_key(k, 0))
