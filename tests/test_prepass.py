"""The prepass hook: a style's prepass runs once per render, training run or compare, before any
path is traced, and every render of the run (exact, training, cached, reference) shares its
result; a run without one runs and records nothing; a failing prepass fails in one line and
loses nothing already written."""

import json
import os

import numpy as np
import pytest
import yaml

from nlnrc_style.errors import ConfigError
from nlnrc_style.resolved_run import RenderOptions, resolve_run
from nlnrc_style.styles import base
from nlnrc_style.styles.base import Prepass, Style, StyleParams
from training.cli import main

#: Each prepass call: (seed, id of the tracer); cleared by the fixture.
CALLS: list[tuple[int, int]] = []
#: The prepass results the style saw when it was evaluated.
SEEN: set[int] = set()
#: Make the prepass raise (a module switch, so a resumed run keeps its scene hash).
FAIL = {"on": False}


class _ScaleParams(StyleParams):
    factor: float = 0.5


class PrepassScale(Style):
    """Test-only: g(I) = factor * I, with ``factor`` taken from its prepass result."""

    name = "test_prepass_scale"
    Params = _ScaleParams

    def prepass(self):
        return Prepass(("test_prepass_scale", self.p.factor), self._anchor)

    def _anchor(self, scene, tracer, seed):
        CALLS.append((seed, id(tracer)))
        if FAIL["on"] == "config":
            raise ConfigError("needs a perspective camera")
        if FAIL["on"]:
            raise ValueError("no anchors\nin the scene")  # two lines: the error must still be one
        assert scene.width > 0 and tracer is not None
        return {"factor": self.p.factor, "call": len(CALLS)}

    def apply(self, I, theta):
        r = self.prepass_result
        SEEN.add(r["call"])
        return I * r["factor"]


@pytest.fixture(autouse=True)
def _style(monkeypatch):
    monkeypatch.setitem(base._REGISTRY, PrepassScale.name, PrepassScale)  # not left for other tests
    CALLS.clear()
    SEEN.clear()
    FAIL["on"] = False
    yield


TINY = ["--set", "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
        "training.batches_per_iter=1", "--no-progress"]


def _config(tmp_path, name="pp", factor=0.5, styled=True) -> str:
    d = {"scene": "cornell-box",
         "styles": {"s": {"type": PrepassScale.name if styled else "gamma",
                          **({"factor": factor} if styled else {})}},
         "global_style": "s",  # every vertex, the light's too
         "exact": {"inner_samples": [2, 1]}, "render": {"spp": 1, "width": 8, "height": 8, "seed": 3},
         "cache": {"network": {"otype": "FullyFusedMLP", "n_neurons": 8, "n_hidden_layers": 1}},
         "training": {"iterations": 2, "checkpoint_every": 1}, "cached": {"gather": 2},
         "compare": {"reference_spp": 1, "reference_inner_samples": [4, 1], "exact_spp": [1],
                     "train_iterations": [1, 2], "cached_spp": 1}}
    p = tmp_path / f"{name}.yaml"
    p.write_text(yaml.safe_dump(d))
    return str(p)


def _report(path):
    return json.loads(open(path).read())


def test_render_runs_the_prepass_once_and_the_style_reads_its_result(tmp_path):
    out = {}
    for f in (0.5, 1.0):
        cfg = _config(tmp_path, f"pp{f}", factor=f)
        CALLS.clear()
        SEEN.clear()
        assert main(["render", cfg, "--out", str(tmp_path / f"r{f}.exr"), "--no-progress"]) == 0
        assert len(CALLS) == 1 and CALLS[0][0] == 3  # the run's seed (render.seed)
        assert SEEN == {1}  # every evaluation read the one result
        rep = _report(tmp_path / f"r{f}.report.json")
        assert rep["timings_s"]["prepass"] >= 0 and list(rep["timings_s"])[:3] == ["load", "prepass", "kernel_warm_up"]
        out[f] = np.array(rep["image_mean_rgb"])
    # The output depends on the result: the same paths (same seed), every styled vertex halved.
    assert np.all(out[0.5] > 0) and np.all(out[0.5] <= 0.5 * out[1.0] + 1e-9)


def test_one_prepass_for_a_training_run_and_for_compare(tmp_path):
    cfg = _config(tmp_path)
    run = tmp_path / "train"
    assert main(["train", cfg, "--out", str(run)] + TINY) == 0
    assert len(CALLS) == 1 and SEEN == {1}  # training targets read it
    assert _report(run / "report.json")["timings_s"]["prepass"] >= 0
    CALLS.clear()
    SEEN.clear()
    cmp = tmp_path / "cmp"
    assert main(["compare", cfg, "--out", str(cmp)] + TINY) == 0  # reference + exact + 2 trainings + 2 cached
    assert len(CALLS) == 1 and SEEN == {1}
    rep = _report(cmp / "report.json")
    assert rep["timings_s"]["prepass"] >= 0 and [e["mode"] for e in rep["entries"]] == ["exact", "cached", "cached"]


def test_a_cached_render_runs_the_prepass_once(tmp_path):
    cfg = _config(tmp_path)
    run = tmp_path / "train"
    assert main(["train", cfg, "--out", str(run)] + TINY) == 0
    CALLS.clear()
    SEEN.clear()
    ck = str(run / "checkpoints" / "step-000000002.ckpt")
    assert main(["render", cfg, "--mode", "cached", "--checkpoint", ck, "--out", str(tmp_path / "c.exr"),
                 "--no-progress"]) == 0
    assert len(CALLS) == 1 and SEEN == {1}
    rep = _report(tmp_path / "c.report.json")
    assert rep["mode"] == "cached" and rep["timings_s"]["prepass"] >= 0


def test_a_run_without_a_prepass_runs_and_records_nothing(tmp_path):
    cfg = _config(tmp_path, styled=False)
    run = resolve_run(cfg, RenderOptions())
    assert run.mode == "exact" and run.styleset.prepasses() == {}
    assert run.run_prepass() == {} and run.prepass_seconds is None
    assert "tracer" not in run.__dict__  # no BVH built for nothing
    assert main(["render", cfg, "--out", str(tmp_path / "r.exr"), "--no-progress"]) == 0
    assert "prepass" not in _report(tmp_path / "r.report.json")["timings_s"]
    assert main(["train", cfg, "--out", str(tmp_path / "t")] + TINY) == 0
    assert "timings_s" not in _report(tmp_path / "t" / "report.json")
    assert main(["compare", cfg, "--out", str(tmp_path / "c")] + TINY) == 0
    assert "timings_s" not in _report(tmp_path / "c" / "report.json")
    assert CALLS == []


def _files(folder):
    return {os.path.relpath(os.path.join(d, f), folder): open(os.path.join(d, f), "rb").read()
            for d, _, fs in os.walk(folder) for f in fs}


def _one_line_error(capsys):
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    return err[0]


def test_a_failing_prepass_fails_in_one_line_and_loses_nothing(tmp_path, monkeypatch, capsys):
    cfg = _config(tmp_path)
    run = tmp_path / "train"
    assert main(["train", cfg, "--out", str(run)] + TINY) == 0
    before = _files(run)
    capsys.readouterr()
    FAIL["on"] = True
    expected = (f"nlnrc-style: error: {cfg}: styles.s: the prepass of style type 'test_prepass_scale' failed: "
                "ValueError: no anchors in the scene")
    # A resumed training run: its checkpoints, loss curve and report stay as they were.
    assert main(["train", cfg, "--set", "training.iterations=4", "--out", str(run), "--resume"] + TINY) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert err[0].startswith("resumed from") and err[1:] == [expected]
    assert _files(run) == before
    # render, train and compare write nothing and make no run folder.
    monkeypatch.chdir(tmp_path)
    for argv in (["render", cfg, "--no-progress"], ["render", cfg, "--out", "out/r.exr", "--no-progress"],
                 ["train", cfg] + TINY, ["compare", cfg] + TINY, ["compare", cfg, "--out", "cmp"] + TINY):
        assert main(argv) == 1, argv
        assert _one_line_error(capsys) == expected
    assert not os.path.exists("runs") and not os.path.exists("out") and not os.path.exists("cmp")
    # With --debug the cause is kept (raised from the style's error).
    with pytest.raises(Exception) as e:
        main(["--debug", "render", cfg, "--no-progress"])
    assert isinstance(e.value.__cause__, ValueError)
    # A prepass that finds bad input says so as bad input (status 2), naming the style.
    FAIL["on"] = "config"
    assert main(["render", cfg, "--no-progress"]) == 2
    assert _one_line_error(capsys) == f"nlnrc-style: error: {cfg}: styles.s: needs a perspective camera"
