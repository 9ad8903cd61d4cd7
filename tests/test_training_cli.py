"""train / compare / render --mode cached end to end on tiny budgets."""

import json
import os

import numpy as np
import pytest

from training.cli import main

#: The compare configs take their reference's noise out with a control cache
#: (tests/test_reference_control.py); the tests of other parts of compare go without it.
NO_CONTROL = ["--set", "compare.reference_control=false"]
TINY = ["--set", "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
        "training.batches_per_iter=1", "--width", "8", "--height", "8", "--no-progress"]


def test_train_then_cached_render(tmp_path, capsys):
    run = tmp_path / "run"
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=3", "--set",
                 "training.checkpoint_every=2", "--out", str(run)] + TINY) == 0
    rep = json.loads((run / "report.json").read_text())
    assert rep["iterations"] == 3 and rep["feature_spec"]["fields"][0] == ["position", 3]
    assert sorted(os.listdir(run / "checkpoints")) == ["step-000000002.ckpt", "step-000000003.ckpt"]
    assert (run / "loss.csv").read_text().count("\n") == 4 and (run / "loss.png").stat().st_size > 0
    err = capsys.readouterr().err
    assert "cache inputs" in err
    # The plan, with reasons: cel-cornell's materials are all diffuse, of one roughness.
    assert "inputs.wo = 0: every material is diffuse" in err and "inputs.roughness = 0:" in err
    assert "training.query_boost = auto: half the batch draws" in err and "cached.gather_glossy = 0:" in err
    assert "cache.split_direct = False: off" in err
    ck = str(run / "checkpoints" / "step-000000003.ckpt")
    out = tmp_path / "c.exr"
    assert main(["render", "configs/cel-cornell.yaml", "--mode", "cached", "--checkpoint", ck, "--spp", "1",
                 "--width", "8", "--height", "8", "--out", str(out), "--no-progress"]) == 0
    r = json.loads((tmp_path / "c.report.json").read_text())
    assert r["mode"] == "cached" and r["cached"]["step"] == 3 and r["counters"]["nan_caught"] == 0
    # Resume continues to the new iteration count from the newest checkpoint.
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=4", "--out", str(run),
                 "--resume"] + TINY) == 0
    assert json.loads((run / "report.json").read_text())["iterations"] == 4


def test_bad_exact_curves_are_refused_in_one_line(capsys):
    assert main(["compare", "configs/cel-compare.yaml", "--set", "compare.exact_inner_samples=[[16], [0]]"]
                + TINY) == 2
    assert "compare.exact_inner_samples: Value error, needs one or more settings" in capsys.readouterr().err
    assert main(["compare", "configs/cel-compare.yaml", "--set", "compare.reference_inner_samples=[]"] + TINY) == 2
    assert "compare.reference_inner_samples: Value error, needs one or more counts" in capsys.readouterr().err


def test_run_directory_that_is_a_file_is_refused(tmp_path, capsys):
    f = tmp_path / "not-a-dir"
    f.write_text("keep me")
    assert main(["train", "configs/cel-cornell.yaml", "--out", str(f)] + TINY) == 2
    assert "--out: exists and is not a directory" in capsys.readouterr().err
    assert f.read_text() == "keep me"


def test_cached_render_errors(tmp_path, capsys):
    assert main(["render", "configs/cel-cornell.yaml", "--mode", "cached", "--no-progress"]) == 2
    assert "--mode cached needs --checkpoint" in capsys.readouterr().err
    assert main(["render", "configs/cel-cornell.yaml", "--mode", "cached", "--checkpoint",
                 str(tmp_path / "none.ckpt"), "--no-progress"]) == 2
    assert "checkpoint not found" in capsys.readouterr().err
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=0", "--no-progress"]) == 2
    assert "training.iterations: Input should be greater than or equal to 1" in capsys.readouterr().err


def test_compare_writes_json_and_html(tmp_path, capsys):
    out = tmp_path / "cmp"
    assert main(["compare", "configs/cel-compare.yaml", "--out", str(out), "--set", "compare.reference_spp=2",
                 "--set", "compare.reference_inner_samples=[32]", "--set", "compare.exact_spp=[1,2]",
                 "--set", "compare.train_iterations=[1,2]", "--set", "compare.cached_spp=1",
                 "--set", "compare.exact_inner_samples=[[4],[1]]"] + NO_CONTROL + TINY) == 0
    rep = json.loads((out / "report.json").read_text())
    modes = [e["mode"] for e in rep["entries"]]
    assert modes == ["exact"] * 4 + ["cached"] * 2
    assert [e["inner_samples"] for e in rep["entries"][:4]] == [[4], [4], [1], [1]]
    for e in rep["entries"][4:]:
        if e["ratio_to_exact"] is not None:
            assert e["ratio_to_exact"] == pytest.approx(e["rel_mse"] / e["exact_rel_mse_at_equal_time"])
            # The best curve gives the largest ratio of the per-setting ones.
            per = [r for r in e["ratio_by_exact_setting"].values() if r is not None]
            assert e["ratio_to_exact"] == pytest.approx(max(per))
    assert set(rep["by_exact_setting"]) == {"[4]", "[1]"}
    assert all(e["rel_mse"] >= 0 and e["seconds"] > 0 for e in rep["entries"])
    cached = [e for e in rep["entries"] if e["mode"] == "cached"]
    assert cached[1]["train_seconds"] > cached[0]["train_seconds"]  # training time accumulates
    page = (out / "report.html").read_text()
    assert page.count("data:image/png;base64,") >= 6 and "Speed against error" in page
    assert (out / "reference.png").exists() and (out / "exact-N4-1spp.png").exists()
    assert "Where the cached error comes from" in page and 'id="verdicts"' in page
    # The reference again, from the first run's file: its settings come from the file's header.
    ref = str(out / "reference.exr")
    again = ["compare", "configs/cel-compare.yaml", "--set", f"compare.reference_exr={ref}", "--set",
             "compare.exact_spp=[1]", "--set", "compare.train_iterations=[1]", "--set", "compare.cached_spp=1"
             ] + NO_CONTROL + TINY
    assert main(again + ["--out", str(tmp_path / "cmp2")]) == 0
    rep2 = json.loads((tmp_path / "cmp2" / "report.json").read_text())
    assert rep2["reference"] == {"exr": ref, "spp": 2, "inner_samples": [32],
                                 "seconds": pytest.approx(rep["reference"]["seconds"], rel=1e-6),
                                 "seed": rep["reference"]["seed"]}
    assert rep2["diagnosis"]["cached"]["pixels"] > 0  # the file's I channels are there
    assert rep2["off_emitters"]["margin_px"] == 2 and rep2["off_emitters"]["pixels_left_out"] < 64
    for e in rep2["entries"]:
        assert 0 <= e["rel_mse_off_emitters"] and np.isfinite(e["rel_mse_off_emitters"])
    # Not for another style: refused in one line, nothing written.
    capsys.readouterr()
    assert main(again + ["--out", str(tmp_path / "cmp3"), "--set", "styles.cel.levels=[0.1,0.4,0.9]"]) == 2
    err = capsys.readouterr().err.strip()
    assert "compare.reference_exr" in err and "another scene, camera, styles" in err and len(err.splitlines()) == 1
    assert not (tmp_path / "cmp3").exists()


def test_exact_at_takes_the_best_curve_and_crossover_uses_it():
    from training.compare import crossover, exact_at

    ex = [{"mode": "exact", "inner_samples": [4], "seconds": t, "rel_mse": m} for t, m in ((1, 0.1), (10, 0.05))]
    ex += [{"mode": "exact", "inner_samples": [16], "seconds": t, "rel_mse": m} for t, m in ((4, 0.2), (40, 0.01))]
    assert exact_at(ex, 0.5) is None  # nothing that fast
    assert exact_at(ex, 1.0) == pytest.approx(0.1)
    assert exact_at(ex, np.sqrt(10)) == pytest.approx(np.sqrt(0.1 * 0.05))  # log-log midpoint
    assert exact_at(ex, 40.0) == pytest.approx(0.01)  # the N = 16 curve is better there
    assert exact_at(ex, 100.0) == pytest.approx(0.01 * 2.5 ** np.log10(0.05))  # N = 16's last slope, extended
    cached = [{"mode": "cached", "seconds": 5.0, "rel_mse": 0.04},
              {"mode": "cached", "seconds": 40.0, "rel_mse": 0.002}]
    assert crossover(ex + cached) == 5.0  # exact at 5 s is about 0.07
    assert crossover(ex + cached, 0.25) == 40.0  # 0.002 < 0.25 x 0.01
    assert crossover(ex + cached, 0.1) is None
    assert exact_at(ex, 40.0, (4,)) == pytest.approx(0.05 * 4 ** np.log10(0.5))  # one curve only
    assert crossover(ex + cached, 0.25, (4,)) == 40.0 and crossover(ex + cached, 1.0, (16,)) == 5.0


def test_exact_curves_extend_robustly_past_their_last_point():
    """Extrapolation takes its slope from points at least 2x apart in time and never rises:
    two exact renders that took almost the same time (timing noise) cannot send the extended
    curve to 0 or infinity."""
    from training.compare import exact_at

    def curve(pts):
        return [{"mode": "exact", "inner_samples": [1], "seconds": t, "rel_mse": m} for t, m in pts]

    close = curve([(1.0, 0.1), (1.0001, 0.05)])
    assert exact_at(close, 10.0) == pytest.approx(0.05)  # no trend to extend: flat
    inverted = curve([(1.0, 0.1), (1.0001, 0.2)])  # the 2-spp render happened to be faster
    assert exact_at(inverted, 50.0) == pytest.approx(0.2)  # never upward
    three = curve([(1.0, 0.1), (1.5, 0.09), (4.0, 0.05)])
    slope = np.log(0.05 / 0.09) / np.log(4.0 / 1.5)  # from the latest point at most half as long
    assert exact_at(three, 8.0) == pytest.approx(0.05 * 2.0 ** slope)
    assert 0.0 < exact_at(curve([(0.010, 0.3), (0.0100001, 1e-9)]), 1e3) < np.inf


def test_cached_render_of_a_bare_builtin_scene(tmp_path, capsys):
    """`train` takes a bare scene (a run config without styles); so does `render --mode cached`,
    with the run-config sections (here cached.gather) given by --set."""
    run = tmp_path / "cb"
    assert main(["train", "cornell-box", "--set", "training.iterations=2", "--out", str(run)] + TINY) == 0
    ck = str(run / "checkpoints" / "step-000000002.ckpt")
    out = tmp_path / "c.exr"
    assert main(["render", "cornell-box", "--mode", "cached", "--checkpoint", ck, "--set", "cached.gather=0",
                 "--spp", "1", "--width", "8", "--height", "8", "--out", str(out), "--no-progress"]) == 0
    r = json.loads((tmp_path / "c.report.json").read_text())
    assert r["mode"] == "cached" and r["cached"]["step"] == 2 and r["cached"]["gather"] == 0
    assert r["counters"]["nan_caught"] == 0 and max(r["image_mean_rgb"]) > 0
    # A plain render has no run-config sections: refused in one line, not ignored.
    capsys.readouterr()
    assert main(["render", "cornell-box", "--set", "cached.gather=0", "--spp", "1", "--width", "4", "--height",
                 "4", "--out", str(tmp_path / "p.exr"), "--no-progress"]) == 2
    assert "cached.gather: a run-config setting" in capsys.readouterr().err


def _files(root):
    return {p: p.read_bytes() for p in sorted(root.rglob("*")) if p.is_file()}


def test_resume_refuses_a_changed_cache_and_says_when_nothing_is_left(tmp_path, capsys):
    """--resume with another network or encoding continued with the checkpoint's while the run's
    config.yaml claimed the new one; fewer iterations than done trained nothing without a word."""
    run = tmp_path / "run"
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=2", "--out", str(run)] + TINY) == 0
    before = _files(run)
    capsys.readouterr()
    resume = ["train", "configs/cel-cornell.yaml", "--out", str(run), "--resume", "--set", "training.iterations=3"]
    assert main(resume + ["--set", "cache.network.n_neurons=32"] + TINY) == 2
    err = capsys.readouterr().err.strip()
    assert "step-000000002.ckpt: the config's cache differs from the checkpoint's: cache.network.n_neurons 64 -> 32" \
        in err and len(err.splitlines()) == 1, err
    assert main(resume + ["--set", "cache.encodings={position: {otype: HashGrid, n_levels: 4}}"] + TINY) == 2
    assert "cache.encoding.nested[0].otype TriangleWave -> HashGrid" in capsys.readouterr().err
    assert _files(run) == before  # nothing written
    assert main(["train", "configs/cel-cornell.yaml", "--out", str(run), "--resume", "--set",
                 "training.iterations=1"] + TINY) == 0
    assert "nothing to train: the run is at iteration 2 and training.iterations is 1" in capsys.readouterr().err
    assert _files(run) == before


def test_a_checkpoint_that_cannot_be_written_keeps_the_run_elsewhere(tmp_path, monkeypatch, capsys):
    import errno
    import tempfile

    from training import trainer

    run, tmp = tmp_path / "run", tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    orig = trainer.save_checkpoint

    def full_disk(path, *a, **kw):
        if str(path).startswith(str(run)):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)
        return orig(path, *a, **kw)

    monkeypatch.setattr(trainer, "save_checkpoint", full_disk)
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=2", "--out", str(run)] + TINY) == 1
    err = capsys.readouterr().err.strip().splitlines()[-1]
    (rescue,) = tmp.iterdir()
    assert err == (f"nlnrc-style: error: could not write {run / 'checkpoints' / 'step-000000002.ckpt'} (No space "
                   f"left on device); the run so far (iteration 2) is in {rescue}{os.sep} instead (continue with "
                   f"--out {rescue} --resume)")
    assert (rescue / "checkpoints" / "step-000000002.ckpt").exists()
    assert json.loads((rescue / "report.json").read_text())["iterations"] == 2


def test_train_says_it_compiles_on_an_empty_kernel_cache(tmp_path, monkeypatch, capsys):
    from nlnrc_style.render import COMPILE_NOTICE

    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "empty-cache"))  # read by the check, not by numba
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=1", "--out",
                 str(tmp_path / "run")] + TINY) == 0
    assert COMPILE_NOTICE in capsys.readouterr().err
