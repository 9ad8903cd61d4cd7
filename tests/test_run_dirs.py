"""Run folders are created exclusively: runs started in the same second get their own folders
(four parallel renders used to share runs/<config>/<timestamp>/ and three outputs were lost)."""

from __future__ import annotations

import os
import threading
import time

from nlnrc_style.render import default_out
from training.cli import _run_dir, main


def _parallel(fn, n=4):
    barrier, out = threading.Barrier(n), []

    def work():
        barrier.wait()
        out.append(fn())

    ts = [threading.Thread(target=work) for _ in range(n)]
    for t in ts:
        t.start()
    for t in ts:
        t.join()
    return out


def test_parallel_render_and_train_folders_are_distinct(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(time, "strftime", lambda fmt, *a: "20260101-000000")  # all in the same second
    outs = _parallel(lambda: default_out("configs/glass.yaml"))
    assert len({os.path.dirname(o) for o in outs}) == 4
    dirs = _parallel(lambda: _run_dir("configs/cel-cornell.yaml", None))
    assert len(set(dirs)) == 4 and all(os.path.isdir(d) and not os.listdir(d) for d in dirs)


def test_renders_in_the_same_second_keep_all_outputs(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(time, "strftime", lambda fmt, *a: "20260101-000000")
    for seed in (1, 2):
        assert main(["render", "cornell-box", "--spp", "1", "--width", "4", "--height", "4", "--seed", str(seed),
                     "--no-progress"]) == 0
    runs = sorted(os.listdir(tmp_path / "runs" / "cornell-box"))
    assert runs == ["20260101-000000", "20260101-000000-2"]
    for r in runs:
        assert sorted(os.listdir(tmp_path / "runs" / "cornell-box" / r)) == [
            "config.yaml", "render.exr", "render.png", "report.json"]
