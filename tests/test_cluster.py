"""Renders as Ray tasks (nlnrc_style.cluster) on a local Ray of 2 workers: the image is
bit-identical to a one-process render whatever the task count and finishing order, a task whose
worker is killed is retried with the same image, bad input fails before any task, and Ctrl-C
writes nothing."""

from __future__ import annotations

import functools
import os
import subprocess
import sys

import numpy as np
import pytest

ray = pytest.importorskip("ray", reason="Ray is in the test extra: make setup installs it")

from nlnrc_style import cluster  # noqa: E402
from nlnrc_style.render import RenderOptions, integrator_of, render_config, resolve_render  # noqa: E402

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
FILM_ARRAYS = ("rgb", "albedo", "normal", "depth", "count", "shape_id")


@pytest.fixture(scope="module")
def local_ray():
    if not ray.is_initialized():
        cluster.connect(2)
    # The fault hook below is defined in this test module, which the workers cannot import.
    ray.cloudpickle.register_pickle_by_value(sys.modules[__name__])
    yield ray
    ray.shutdown()


def one_process(run):
    run.run_prepass()
    it = integrator_of(run)
    it.warm_up()
    return it.render(run.scene.spp, run.seed)


def assert_same_film(a, b):
    for k in FILM_ARRAYS:
        assert np.array_equal(getattr(a, k), getattr(b, k)), k
    assert set(a.extra) == set(b.extra)
    for k in a.extra:
        assert np.array_equal(a.extra[k], b.extra[k]), k


def test_pixel_tasks_cover_the_image_once():
    for n, k in ((100, 7), (5, 8), (1, 3), (4096, 16)):
        t = cluster.pixel_tasks(n, k)
        assert t[0][0] == 0 and t[-1][1] == n
        assert all(b0 == a1 for (_, a1), (b0, _) in zip(t[:-1], t[1:], strict=True))
        sizes = [b - a for a, b in t]
        assert max(sizes) - min(sizes) <= 1 and len(t) == min(n, k)


@pytest.mark.parametrize("config,size", [("cornell-box", (40, 30)), ("configs/cel-cornell.yaml", (32, 24)),
                                         ("configs/lines-cornell.yaml", (32, 24))])
def test_bit_identical_to_one_process_for_any_task_count(local_ray, config, size):
    run = resolve_render(config, RenderOptions(spp=4, width=size[0], height=size[1]))
    ref = one_process(run)
    for tasks in (3, 7):
        res = cluster.render_distributed(run, integrator_of, workers=2, tasks=tasks)
        assert len(res.tasks) == tasks
        assert_same_film(res.film, ref)
        assert res.stats.samples == size[0] * size[1] * 4
    # The work went to more than this process (tasks ran in Ray's worker processes).
    assert os.getpid() not in {t["pid"] for t in res.tasks}


def test_tone_prepass_travels_with_the_run(local_ray):
    run = resolve_render("configs/tone-hatching-mirrors.yaml", RenderOptions(spp=2, width=32, height=24))
    ref = one_process(run)
    res = cluster.render_distributed(run, integrator_of, workers=2, tasks=4)
    assert_same_film(res.film, ref)
    # The lifter's counters are the tasks' sums: as many lifted vertices as in one process.
    assert res.integrator.styling.lifter.counts.sum() == integrator_counts(run)


def integrator_counts(run):
    it = integrator_of(run)
    it.render(run.scene.spp, run.seed)
    return it.styling.lifter.counts.sum()


def kill_once(marker: str, p0: int) -> None:
    """Kill the worker process running the task of pixel 0, the first time only."""
    if p0 == 0 and not os.path.exists(marker):
        with open(marker, "w") as f:
            f.write(str(os.getpid()))
        os._exit(1)


def test_a_killed_task_is_retried_and_the_image_is_the_same(local_ray, tmp_path):
    run = resolve_render("configs/cel-cornell.yaml", RenderOptions(spp=4, width=32, height=24))
    ref = one_process(run)
    marker = str(tmp_path / "killed")
    res = cluster.render_distributed(run, integrator_of, workers=2, tasks=4,
                                     before=functools.partial(kill_once, marker))
    assert os.path.exists(marker), "the fault was not injected"
    killed = int(open(marker).read())
    first = next(t for t in res.tasks if t["pixels"][0] == 0)
    assert first["pid"] != killed  # the retry ran in another worker process
    assert_same_film(res.film, ref)


def test_a_task_error_fails_in_one_line(local_ray):
    run = resolve_render("cornell-box", RenderOptions(spp=1, width=16, height=16))

    def fail(p0):
        raise ValueError("broken on purpose")

    with pytest.raises(cluster.ClusterError) as e:
        cluster.render_distributed(run, integrator_of, workers=2, tasks=2, before=fail)
    msg = str(e.value)
    assert "\n" not in msg and "ValueError" in msg and "broken on purpose" in msg and "render task" in msg


def test_ctrl_c_cancels_and_writes_nothing(local_ray, tmp_path, monkeypatch):
    import nlnrc_style.render as R

    class Bar:
        def update(self, n):
            raise KeyboardInterrupt

        def close(self):
            pass

    monkeypatch.setattr(R, "progress_bar", lambda **kw: Bar())
    out = tmp_path / "r" / "render.exr"
    opts = RenderOptions(spp=2, width=24, height=16, out=str(out), workers=2)
    with pytest.raises(cluster.ClusterInterrupted) as e:
        render_config("cornell-box", opts, log=lambda m: None)
    assert e.value.finished == 1 and e.value.total == 8
    assert "1 of 8 render tasks had finished" in str(e.value)
    assert not out.parent.exists() or not any(out.parent.iterdir())


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "training.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, **(env or {})}, timeout=600)


def test_bad_config_fails_before_any_task(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text("scene: cornell-box\nstyles: {c: {type: cel, thresholds: [0.5], levels: [1, 2, 3]}}\n"
                   "bindings: [{style: c, bsdf: white}]\n")
    r = cli("render", str(bad), "--workers", "2", "--out", str(tmp_path / "x.exr"))
    assert r.returncode == 2, r.stderr
    lines = [ln for ln in r.stderr.splitlines() if ln.strip()]
    assert len(lines) == 1 and str(bad) in lines[0], r.stderr
    assert "Ray" not in r.stderr  # no Ray instance was started
    assert not any(tmp_path.glob("x*"))
    r = cli("render", "cornell-box", "--workers", "0")
    assert r.returncode == 2 and "--workers: must be >= 1, got 0" in r.stderr


def test_cli_render_on_two_workers_matches_one_process(tmp_path):
    from nlnrc_style.outputs import read_exr

    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    common = ["cel-cornell", "--spp", "2", "--width", "24", "--height", "16", "--no-progress"]
    r = cli("render", *common, "--workers", "2", "--out", str(a))
    assert r.returncode == 0, r.stderr
    assert cli("render", *common, "--out", str(b)).returncode == 0
    (ia, _), (ib, _) = read_exr(str(a)), read_exr(str(b))
    assert set(ia) == set(ib)
    for k in ia:
        assert np.array_equal(ia[k], ib[k]), k
    import json

    rep = json.loads((tmp_path / "a.report.json").read_text())
    assert rep["cluster"]["workers"] == 2 and len(rep["cluster"]["tasks"]) == 8


def test_compare_on_ray_gives_the_one_process_images(local_ray, tmp_path):
    """compare --workers 2: the reference as pixel tasks, each exact budget and the cached chain
    as tasks; the reference and the exact renders are bit-identical, the cached ones the same."""
    from nlnrc_style.outputs import read_exr
    from training.cli import main

    args = ["compare", "configs/cel-compare.yaml", "--set", "compare.reference_spp=2", "--set",
            "compare.reference_inner_samples=[16]", "--set", "compare.exact_spp=[1,2]", "--set",
            "compare.train_iterations=[1,2]", "--set", "compare.cached_spp=1", "--set", "training.paths_per_iter=256",
            "--set", "training.batch_size=256", "--set", "training.batches_per_iter=1", "--width", "8", "--height",
            "8", "--no-progress", "--set", "compare.reference_control=false"]
    one, many = tmp_path / "one", tmp_path / "many"
    assert main(args + ["--out", str(one)]) == 0
    assert main(args + ["--out", str(many), "--workers", "2"]) == 0
    (a, _), (b, _) = read_exr(str(one / "reference.exr")), read_exr(str(many / "reference.exr"))
    assert set(a) == set(b) and all(np.array_equal(a[k], b[k]) for k in a)
    import json

    r1, r2 = (json.loads((d / "report.json").read_text()) for d in (one, many))
    assert [e["mode"] for e in r2["entries"]] == [e["mode"] for e in r1["entries"]]
    for e1, e2 in zip(r1["entries"], r2["entries"], strict=True):
        assert e1["image"] == e2["image"]
        if e1["mode"] == "exact":
            assert e1["rel_mse"] == e2["rel_mse"]
        else:  # trained with one torch thread in the task: the same up to float reduction order
            assert e2["rel_mse"] == pytest.approx(e1["rel_mse"], rel=1e-3)
    # The cached task's checkpoint and loss curve came back into the run folder.
    assert sorted(p.name for p in (many / "checkpoints").iterdir()) == ["step-000000002.ckpt"]
    assert (many / "loss.csv").read_text().count("\n") == 3


def test_render_sweep_on_ray_matches_the_one_process_sweep(local_ray, tmp_path):
    from nlnrc_style.outputs import read_exr
    from training.cli import main

    args = ["render", "cel-cornell", "--spp", "1", "--width", "16", "--height", "12", "--no-progress",
            "--sweep", "render.seed=3,4"]
    assert main(args + ["--out", str(tmp_path / "one")]) == 0
    assert main(args + ["--out", str(tmp_path / "ray"), "--workers", "2"]) == 0
    import json

    idx = json.loads((tmp_path / "ray" / "sweep.json").read_text())
    assert idx["finished"] == 2
    for row in idx["variants"]:
        (a, _), (b, _) = (read_exr(str(tmp_path / d / f"{row['name']}.exr")) for d in ("one", "ray"))
        assert all(np.array_equal(a[k], b[k]) for k in a)
        assert json.loads(open(row["outputs"]["report"]).read())["cluster"]["workers"] == 2


def test_cached_render_on_ray_is_the_one_process_image(local_ray, tmp_path):
    """render --mode cached --workers 2: the checkpoint travels with the task factory (no file
    on the workers) and the image is the one-process cached render's."""
    from nlnrc_style.outputs import read_exr
    from training.cli import main

    run = tmp_path / "run"
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=2", "--set",
                 "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
                 "training.batches_per_iter=1", "--width", "16", "--height", "12", "--no-progress",
                 "--out", str(run)]) == 0
    ck = str(run / "checkpoints" / "step-000000002.ckpt")
    common = ["render", "configs/cel-cornell.yaml", "--mode", "cached", "--checkpoint", ck, "--spp", "2",
              "--width", "16", "--height", "12", "--no-progress"]
    assert main(common + ["--out", str(tmp_path / "a.exr")]) == 0
    assert main(common + ["--out", str(tmp_path / "b.exr"), "--workers", "2"]) == 0
    (a, _), (b, _) = read_exr(str(tmp_path / "a.exr")), read_exr(str(tmp_path / "b.exr"))
    assert set(a) == set(b) and all(np.array_equal(a[k], b[k]) for k in a)
    import json

    rep = json.loads((tmp_path / "b.report.json").read_text())
    assert rep["cached"]["step"] == 2 and len(rep["cluster"]["tasks"]) == 8
