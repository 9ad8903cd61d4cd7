"""One resolved run per command: config, scene, tracer, styles, seed and mode built once and
passed down; a cached render loads its scene and builds its BVH once."""

import subprocess
import sys

import pytest

from nlnrc_style import resolved_run
from nlnrc_style.resolved_run import RenderOptions, ResolvedRun, resolve_run
from training.cli import main

TINY = ["--set", "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
        "training.batches_per_iter=1", "--width", "8", "--height", "8", "--no-progress"]


@pytest.mark.parametrize("order", [("run_config", "render"), ("render", "run_config"), ("resolved_run", "render")])
def test_no_import_cycle(order):
    code = "; ".join(f"import nlnrc_style.{m}" for m in order)
    subprocess.run([sys.executable, "-c", code], check=True)


@pytest.mark.parametrize("config, command, opts, mode", [
    ("configs/cel-cornell.yaml", "render", {}, "exact"),
    ("configs/cel-cornell.yaml", "render", {"mode": "cached"}, "cached"),
    ("cornell-box", "render", {}, "plain"),
    ("cornell-box", "render", {"mode": "exact"}, "plain"),
    ("cornell-box", "train", {}, "train"),
    ("configs/cel-cornell.yaml", "compare", {}, "compare"),
])
def test_the_mode_and_what_the_run_holds(config, command, opts, mode):
    run = resolve_run(config, RenderOptions(width=8, height=8, seed=5, **opts), command)
    assert isinstance(run, ResolvedRun) and run.mode == mode and run.seed == 5
    assert (run.scene.width, run.scene.height) == (8, 8) and run.scene_dict["sensor"]["film"]["width"] == 8
    assert run.bare == (config == "cornell-box") and run.cfg.scene is not None
    assert bool(run.styleset.styles) == (not run.bare)
    assert "tracer" not in run.__dict__  # the BVH is built on first use, after the checks
    assert run.tracer is run.tracer
    # What config.yaml and the config hash record: a bare scene's run config only when it is one.
    assert set(run.resolved) == ({"scene"} if run.bare and mode == "plain" else {"run", "scene"})


def test_a_cached_render_loads_the_scene_and_builds_the_bvh_once(tmp_path, monkeypatch):
    run = tmp_path / "run"
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=1", "--out", str(run)]
                + TINY) == 0
    counts = {"scene": 0, "bvh": 0}
    load, tracer = resolved_run.load_scene_dict, resolved_run.EmbreeTracer

    def counting_load(*a, **k):
        counts["scene"] += 1
        return load(*a, **k)

    class CountingTracer(tracer):
        def __init__(self, *a, **k):
            counts["bvh"] += 1
            super().__init__(*a, **k)

    monkeypatch.setattr(resolved_run, "load_scene_dict", counting_load)
    monkeypatch.setattr(resolved_run, "EmbreeTracer", CountingTracer)
    ck = str(run / "checkpoints" / "step-000000001.ckpt")
    out = tmp_path / "c.exr"
    assert main(["render", "configs/cel-cornell.yaml", "--mode", "cached", "--checkpoint", ck, "--spp", "1",
                 "--width", "8", "--height", "8", "--out", str(out), "--no-progress"]) == 0
    assert counts == {"scene": 1, "bvh": 1}
    counts.update(scene=0, bvh=0)
    assert main(["render", "configs/cel-cornell.yaml", "--spp", "1", "--width", "8", "--height", "8", "--out",
                 str(tmp_path / "e.exr"), "--no-progress"]) == 0
    assert counts == {"scene": 1, "bvh": 1}
