"""The command line end to end on tiny renders."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from nlnrc_style.outputs import read_exr
from training.cli import main

CONFIGS = sorted(f[:-5] for f in os.listdir("configs") if f.endswith(".yaml"))


def test_render_writes_exr_png_and_report(tmp_path, capsys):
    out = tmp_path / "cb.exr"
    rc = main(["render", "cornell-box", "--spp", "2", "--width", "16", "--height", "12", "--seed", "3",
               "--out", str(out), "--no-progress", "--set", "integrator.max_depth=3"])
    assert rc == 0
    assert out.exists() and (tmp_path / "cb.png").exists()
    rep = json.loads((tmp_path / "cb.report.json").read_text())
    assert rep["spp"] == 2 and rep["seed"] == 3 and rep["width"] == 16 and rep["height"] == 12
    assert rep["samples_done"] == 16 * 12 * 2 and not rep["interrupted"]
    assert rep["rays"]["camera"] == 16 * 12 * 2 and rep["rays_total"] >= rep["rays"]["camera"]
    assert rep["counters"]["nan_caught"] == 0 and rep["timings_s"]["render"] > 0
    ch, header = read_exr(str(out))
    assert ch["R"].shape == (12, 16) and header["spp"] == 2 and header["config_hash"] == rep["config_hash"]
    assert "wrote" in capsys.readouterr().out
    cfg = (tmp_path / "cb.config.yaml").read_text()
    assert "max_depth: 3" in cfg


def test_default_output_goes_to_a_run_directory(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    assert main(["render", os.path.join(os.path.dirname(__file__), "..", "configs", "dof.yaml"),
                 "--spp", "1", "--width", "8", "--height", "6", "--no-progress"]) == 0
    runs = list((tmp_path / "runs" / "dof").iterdir())
    assert len(runs) == 1
    assert sorted(os.listdir(runs[0])) == ["config.yaml", "render.exr", "render.png", "report.json"]


@pytest.mark.parametrize("args, match", [
    (["render", "no-such-config"], "no-such-config: config not found"),
    (["render", "cornell-box", "--spp", "0"], "--spp: must be >= 1, got 0"),
    (["render", "cornell-box", "--set", "sensor.film.width=-2"], "sensor.film.width: must be >= 1"),
    (["render", "cornell-box", "--set", "sensor.nope.x=1"], "no such key 'sensor.nope'"),
    (["render", "cornell-box", "--set", "white.reflectance=oops"], "white.reflectance: expected a float"),
])
def test_bad_input_exits_2_with_one_line(args, match, capsys):
    assert main(args + ["--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert match in err and len(err.splitlines()) == 1 and "Traceback" not in err


def test_no_traceback_unless_debug():
    r = subprocess.run([sys.executable, "-m", "training.cli", "render", "missing.yaml"], capture_output=True, text=True)
    assert r.returncode == 2 and "Traceback" not in r.stderr and "missing.yaml" in r.stderr
    r = subprocess.run([sys.executable, "-m", "training.cli", "--debug", "render", "missing.yaml"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "Traceback" in r.stderr


def test_interrupt_writes_the_image_so_far(tmp_path, monkeypatch, capsys):
    from nlnrc_style.integrators import path_wavefront

    orig = path_wavefront.PathTracer._camera_part

    def interrupted(self, flat, *a):
        if len(flat) == 64 and flat[0] == 64:  # the render's second part of 64 samples
            raise KeyboardInterrupt
        return orig(self, flat, *a)

    monkeypatch.setattr(path_wavefront.PathTracer, "_camera_part", interrupted)
    monkeypatch.setattr(path_wavefront, "PART", 64)
    out = tmp_path / "i.exr"
    rc = main(["render", "cornell-box", "--spp", "4", "--width", "16", "--height", "16", "--out", str(out),
               "--no-progress"])
    assert rc == 130
    rep = json.loads((tmp_path / "i.report.json").read_text())
    assert rep["interrupted"] and rep["samples_done"] == 64 < rep["samples_requested"]
    ch, header = read_exr(str(out))
    assert np.count_nonzero(ch["R"]) > 0
    assert "interrupted" in capsys.readouterr().err
    # The header says what the image holds, not only what was asked for.
    assert header["spp"] == 4 and header["interrupted"] == 1
    assert header["samples_done"] == 64 and header["spp_done"] == pytest.approx(64 / 256)


def test_a_finished_render_says_so_in_its_header(tmp_path):
    out = tmp_path / "f.exr"
    assert main(["render", "cornell-box", "--spp", "2", "--width", "4", "--height", "4", "--out", str(out),
                 "--no-progress"]) == 0
    _, header = read_exr(str(out))
    assert header["interrupted"] == 0 and header["spp_done"] == 2 and header["samples_done"] == 32


@pytest.mark.parametrize("name", CONFIGS)
def test_every_config_renders_as_it_is(name, tmp_path):
    assert main(["render", f"configs/{name}.yaml", "--spp", "1", "--width", "8", "--height", "6",
                 "--out", str(tmp_path / "c.exr"), "--no-progress"]) == 0
    rep = json.loads((tmp_path / "c.report.json").read_text())
    assert rep["counters"]["nan_caught"] == 0 and max(rep["image_mean_rgb"]) > 0


def test_set_reaches_list_items_and_names_them(tmp_path, capsys):
    assert main(["render", "configs/cel-cornell.yaml", "--set", "bindings[0].style=nope", "--no-progress"]) == 2
    assert "bindings[0].style: unknown style 'nope' (defined: cel)" in capsys.readouterr().err
    assert main(["render", "configs/cel-cornell.yaml", "--set", "bindings.5.style=x", "--no-progress"]) == 2
    assert "no item '5' in a list of 3" in capsys.readouterr().err
    out = tmp_path / "o.exr"
    assert main(["render", "cornell-box", "--set", "white.reflectance.value[0]=0.25", "--spp", "1", "--width", "4",
                 "--height", "4", "--out", str(out), "--no-progress"]) == 0
    assert "- 0.25" in (tmp_path / "o.config.yaml").read_text()
