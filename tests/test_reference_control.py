"""The compare's reference with a control variate (training/reference_control.py)."""

import json

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.integrators import PathTreeIntegrator
from nlnrc_style.render import RenderOptions
from training.cli import main
from training.compare import REFERENCE_SEED_OFFSET, rel_mse
from training.reference_control import controlled_reference
from training.session import open_session

SMALL = {"training.paths_per_iter": 2048, "training.batch_size": 2048, "training.batches_per_iter": 2,
         "compare.control_iterations": 30, "compare.control_spp": 256}


def _session():
    return open_session("configs/cel-compare.yaml", RenderOptions(width=24, height=24, overrides=SMALL), "compare")


def _exact(s, spp, seed, n_d=32):
    ex = s.cfg.exact.model_copy(update={"inner_samples": [n_d]})
    it = PathTreeIntegrator(s.scene, s.tracer, s.styleset, ex)
    it.warm_up()
    return it.render(spp, seed).images()


@pytest.mark.slow
def test_the_control_variate_brings_a_few_sample_reference_closer_to_a_many_sample_one():
    """A 4-spp reference of cel-compare (its cel band edges and the light's silhouette make its
    pixels noisy) against one of 64 spp with the same estimator (N_d = 32, so the same
    expectation): with the control variate its error is well under half the raw one's. A control
    that moved the expectation, or that did not cancel the camera samples' noise, would not get there."""
    s = _session()
    seed = s.seed + REFERENCE_SEED_OFFSET
    raw = _exact(s, 4, seed)
    truth = _exact(s, 64, 77)
    out, info = controlled_reference(s, {"rgb": raw["rgb"], "depth": raw["depth"].astype(np.float32)}, 4, seed,
                                     log=lambda m: None)
    e_raw, e_ctl = rel_mse(raw["rgb"], truth["rgb"]), rel_mse(out, truth["rgb"])
    assert e_ctl < 0.5 * e_raw, (e_raw, e_ctl)
    assert info["iterations"] == 30 and info["spp"] == 256
    assert info["rel_mse_raw_to_controlled"] == pytest.approx(rel_mse(raw["rgb"], out), rel=1e-6)
    assert np.all(np.isfinite(out))


def test_a_reference_whose_camera_samples_are_not_repeated_is_refused_before_training():
    s = _session()
    raw = _exact(s, 2, s.seed + REFERENCE_SEED_OFFSET, n_d=2)
    with pytest.raises(ConfigError) as e:  # told another seed than it was rendered with
        controlled_reference(s, {"rgb": raw["rgb"], "depth": raw["depth"].astype(np.float32)}, 2, 12345,
                             log=lambda m: None)
    assert e.value.key == "compare.reference_control" and "camera samples" in str(e.value)


def test_compare_writes_the_controlled_reference_and_reuses_it_without_controlling_again(tmp_path, capsys):
    tiny = ["--set", "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
            "training.batches_per_iter=1", "--width", "8", "--height", "8", "--no-progress",
            "--set", "compare.exact_spp=[1]", "--set", "compare.train_iterations=[1]", "--set", "compare.cached_spp=1",
            "--set", "compare.reference_control=true", "--set", "compare.control_iterations=2",
            "--set", "compare.control_spp=8"]
    out = tmp_path / "cmp"
    assert main(["compare", "configs/cel-compare.yaml", "--out", str(out), "--set", "compare.reference_spp=2",
                 "--set", "compare.reference_inner_samples=[8]"] + tiny) == 0
    rep = json.loads((out / "report.json").read_text())
    ctl = rep["reference"]["control"]
    assert ctl["iterations"] == 2 and ctl["spp"] == 8 and ctl["rel_mse_raw_to_controlled"] >= 0
    assert (out / "reference.exr").exists() and (out / "reference-controlled.exr").exists()
    assert "its pixel noise taken out by a control variate" in (out / "report.html").read_text()
    again = tmp_path / "cmp2"
    capsys.readouterr()
    assert main(["compare", "configs/cel-compare.yaml", "--out", str(again), "--set",
                 f"compare.reference_exr={out / 'reference-controlled.exr'}"] + tiny) == 0
    assert "reference control variate" not in capsys.readouterr().err
    rep2 = json.loads((again / "report.json").read_text())
    assert rep2["reference"]["control"] == ctl and rep2["reference"]["spp"] == 2
    assert not (again / "reference-controlled.exr").exists()


def _tiny(*extra):
    return ["--set", "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
            "training.batches_per_iter=1", "--width", "8", "--height", "8", "--no-progress", "--set",
            "compare.reference_spp=2", "--set", "compare.reference_inner_samples=[4]", "--set",
            "compare.control_iterations=2", "--set", "compare.control_spp=4", *extra]


def test_reference_only_writes_the_raw_and_the_controlled_reference_and_names_the_second(tmp_path, capsys):
    out = tmp_path / "ref"
    assert main(["compare", "configs/cel-compare.yaml", "--reference-only", "--out", str(out)] + _tiny()) == 0
    cap = capsys.readouterr()
    lines = [ln for ln in (cap.out + cap.err).splitlines() if ln.startswith("wrote")]
    assert (out / "reference.exr").exists() and (out / "reference-controlled.exr").exists()
    assert lines == [f"wrote {out / 'reference-controlled.exr'}; reuse it with --set "
                     f"compare.reference_exr={out / 'reference-controlled.exr'}"]


def test_an_image_without_the_reference_header_cannot_be_controlled(tmp_path, capsys):
    from nlnrc_style.outputs import write_exr

    img = tmp_path / "any.exr"
    z = np.zeros((8, 8))
    write_exr(str(img), {"rgb": np.ones((8, 8, 3)), "albedo": np.zeros((8, 8, 3)), "normal": np.zeros((8, 8, 3)),
                         "depth": z, "shape_id": z.astype(np.int64) - 1})
    capsys.readouterr()
    assert main(["compare", "configs/cel-compare.yaml", "--set", f"compare.reference_exr={img}", "--set",
                 "compare.reference_control=true", "--out", str(tmp_path / "c")] + _tiny()) == 2
    err = capsys.readouterr().err.strip()
    assert len(err.splitlines()) == 1 and "compare.reference_control" in err and "reference_spp" in err
