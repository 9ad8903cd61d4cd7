"""--cluster ADDRESS and RAY_ADDRESS: a render joins a running Ray cluster (a head started
here with ``ray start``, 2 CPUs) instead of starting its own, with the one-process image."""

from __future__ import annotations

import json
import os
import socket
import subprocess
import sys

import numpy as np
import pytest

pytest.importorskip("ray", reason="Ray is in the test extra: make setup installs it")

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
RAY = os.path.join(os.path.dirname(sys.executable), "ray")


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def head():
    import ray

    if ray.is_initialized():
        ray.shutdown()
    port = free_port()
    env = {**os.environ, "RAY_ENABLE_UV_RUN_RUNTIME_ENV": "0"}
    r = subprocess.run([RAY, "start", "--head", f"--port={port}", "--num-cpus=2", "--include-dashboard=false",
                        "--disable-usage-stats"], capture_output=True, text=True, env=env, timeout=180)
    assert r.returncode == 0, r.stdout + r.stderr
    yield f"127.0.0.1:{port}"
    subprocess.run([RAY, "stop", "--force"], capture_output=True, timeout=120)


def cli(*args, env=None):
    return subprocess.run([sys.executable, "-m", "training.cli", *args], capture_output=True, text=True, cwd=ROOT,
                          env={**os.environ, **(env or {})}, timeout=600)


def test_render_joins_a_running_cluster(head, tmp_path):
    from nlnrc_style.outputs import read_exr

    common = ["render", "cel-cornell", "--spp", "2", "--width", "16", "--height", "12", "--no-progress"]
    assert cli(*common, "--out", str(tmp_path / "one.exr")).returncode == 0
    r = cli(*common, "--cluster", head, "--out", str(tmp_path / "flag.exr"))
    assert r.returncode == 0, r.stderr
    r = cli(*common, "--out", str(tmp_path / "env.exr"), env={"RAY_ADDRESS": head})
    assert r.returncode == 0, r.stderr  # without a flag RAY_ADDRESS alone renders in this process...
    assert "cluster" not in json.loads((tmp_path / "env.report.json").read_text())
    r = cli(*common, "--workers", "2", "--out", str(tmp_path / "envw.exr"), env={"RAY_ADDRESS": head})
    assert r.returncode == 0, r.stderr  # ...and with --workers it joins the cluster it names
    (one, _) = read_exr(str(tmp_path / "one.exr"))
    for name in ("flag", "envw"):
        (img, _) = read_exr(str(tmp_path / f"{name}.exr"))
        assert all(np.array_equal(one[k], img[k]) for k in one), name
        rep = json.loads((tmp_path / f"{name}.report.json").read_text())
        assert rep["cluster"]["address"] == head and rep["cluster"]["workers"] == 2

