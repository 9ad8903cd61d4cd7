"""A list of references for ``compare``: averaged, and their spread estimating the reference's
own error (training/compare.py read_references)."""

from __future__ import annotations

import json

import numpy as np
import pytest

from nlnrc_style.outputs import read_exr
from nlnrc_style.render import RenderOptions
from training.cli import main
from training.compare import read_references, reference_key, reference_own_error, reference_variance
from training.session import open_session

NO_CONTROL = ["--set", "compare.reference_control=false"]
TINY = ["--set", "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
        "training.batches_per_iter=1", "--width", "8", "--height", "8", "--no-progress"]


@pytest.mark.parametrize("spp", [[1, 1, 1, 1], [1, 3]])
def test_the_spread_of_independent_references_estimates_the_variance_of_their_mean(spp):
    rng = np.random.default_rng(3)
    truth = rng.uniform(0.2, 1.0, (300, 300, 3))
    sigma = 0.02  # small against the image, as a reference's noise is (relMSE's weights use the noisy mean)
    w = np.array(spp, float) / sum(spp)
    # each member's noise variance sigma^2 / spp, as a render's
    rgbs = np.stack([truth + rng.normal(0.0, sigma / np.sqrt(n), truth.shape) for n in spp])
    var = reference_variance(rgbs, w)
    want = sigma ** 2 / sum(spp)  # the variance of the spp-weighted mean
    assert var.mean() == pytest.approx(want, rel=0.03)
    # and the reference's own relMSE in rel_mse's weights: what an independent estimate's relMSE
    # against the mean exceeds its relMSE against the truth by
    mean = np.tensordot(w, rgbs, axes=1)
    drop = np.zeros(truth.shape[:2], bool)
    own, own_off = reference_own_error(var, mean, drop)
    other = truth + rng.normal(0.0, sigma, truth.shape)
    gap = (((other - mean) ** 2 - (other - truth) ** 2) / (mean ** 2 + 0.01)).mean()
    assert own == own_off and own == pytest.approx(gap, rel=0.05)


def test_compare_averages_a_list_of_references_and_reports_their_own_error(tmp_path, capsys):
    refs = []
    for seed in (0, 1):
        out = tmp_path / f"ref{seed}"
        assert main(["compare", "configs/cel-compare.yaml", "--reference-only", "--out", str(out), "--set",
                     "compare.reference_spp=2", "--set", "compare.reference_inner_samples=[4]", "--set",
                     f"render.seed={seed}"] + NO_CONTROL + TINY) == 0
        refs.append(str(out / "reference.exr"))
    run = tmp_path / "cmp"
    cmd = ["compare", "configs/cel-compare.yaml", "--set", "compare.exact_spp=[1,4]", "--set",
           "compare.train_iterations=[1]", "--set", "compare.cached_spp=1"] + NO_CONTROL + TINY
    assert main(cmd + ["--out", str(run), "--set", f"compare.reference_exr=[{refs[0]}, {refs[1]}]"]) == 0
    rep = json.loads((run / "report.json").read_text())
    ref = rep["reference"]
    assert ref["exr"] == refs and ref["spp"] == 4 and len(ref["members"]) == 2
    assert ref["seed"] == [m["seed"] for m in ref["members"]] and ref["seed"][0] != ref["seed"][1]
    assert ref["own_rel_mse"] > 0 and ref["own_rel_mse_off_emitters"] > 0
    # every error less the reference's own
    for e in rep["entries"]:
        own = ref["own_rel_mse_off_emitters"]
        assert e["rel_mse_off_emitters_net"] == pytest.approx(e["rel_mse_off_emitters"] - own)
    # the reference is the members' mean (equal spp: equal weights), I channels included
    ch = [read_exr(p)[0] for p in refs]
    session = open_session("configs/cel-compare.yaml", RenderOptions(width=8, height=8, progress=False), "compare")
    rgb, imgs, _ = read_references(refs, session, reference_key(session))
    np.testing.assert_allclose(rgb, np.mean([np.stack([c["R"], c["G"], c["B"]], -1) for c in ch], axis=0),
                               rtol=1e-6)
    np.testing.assert_allclose(imgs["inner_I_r"], (ch[0]["inner_I_r"] + ch[1]["inner_I_r"]) / 2, rtol=1e-6)
    page = (run / "report.html").read_text()
    assert "the mean of 2 references" in page and "less the reference&#x27;s own" in page
    # The same reference twice is not two: refused in one line, nothing written.
    capsys.readouterr()
    assert main(cmd + ["--out", str(tmp_path / "bad"), "--set", f"compare.reference_exr=[{refs[0]}, {refs[0]}]"]) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "compare.reference_exr" in err and "same seed" in err
    assert not (tmp_path / "bad").exists()
