"""Images stay bit-identical to the renders saved before the path-engine refactor (issue 11) for
the same seed, on every route of every integrator (see tests/golden.py)."""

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
        if not np.array_equal(have, want, equal_nan=have.dtype.kind == "f"):
            diff = np.abs(have.astype(np.float64) - want.astype(np.float64))
            pytest.fail(f"{name}::{k}: {np.count_nonzero(diff)} of {diff.size} values differ, max {diff.max():.3g}")
