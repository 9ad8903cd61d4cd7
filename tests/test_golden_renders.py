"""Images stay bit-identical to the renders saved before the path-engine refactor (issue 11) for
the same seed, on every route of every integrator (see tests/golden.py).

One exception: the ``depth`` AOV (camera-space z of the first hit, a three-term dot product in
the compiled kernels) may differ by a few units in the last place between processors, since
the kernels are compiled for the host and fastmath lets the compiler fuse its multiply-adds
differently (goldens recorded on one host, checked on an AMD EPYC: 185 of 320 depths on
glossy.yaml 1 ulp off, every radiance, albedo and normal value identical). Depth is compared
to 4 ulp; a changed first hit moves it by far more."""

import numpy as np
import pytest
from golden import DATA, cases

CASES = cases()


@pytest.fixture(scope="module")
def saved():
    with np.load(DATA) as z:
        return {k: z[k] for k in z.files}


@pytest.mark.parametrize("name", sorted(CASES))
def test_render_is_bit_identical_to_the_saved_one(name, saved):
    got = CASES[name]()
    keys = sorted(k.split("::", 1)[1] for k in saved if k.startswith(name + "::"))
    assert keys == sorted(got), f"{name}: outputs {sorted(got)}, saved {keys}"
    for k in keys:
        want = saved[f"{name}::{k}"]
        have = np.asarray(got[k])
        assert have.shape == want.shape, f"{name}::{k}: shape {have.shape}, saved {want.shape}"
        if k == "depth" and have.dtype == want.dtype and np.isfinite(want).all():
            np.testing.assert_array_max_ulp(have, want, maxulp=4)
            continue
        if not np.array_equal(have, want, equal_nan=have.dtype.kind == "f"):
            diff = np.abs(have.astype(np.float64) - want.astype(np.float64))
            pytest.fail(f"{name}::{k}: {np.count_nonzero(diff)} of {diff.size} values differ, max {diff.max():.3g}")
