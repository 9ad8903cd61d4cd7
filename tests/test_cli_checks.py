"""Command-line checks of issue 10: help texts, config names from any folder, --mode exact on a
plain scene, unknown plugins listed by kind."""

from __future__ import annotations

import json

import pytest

from training.cli import _parser, main

SMALL = ["--spp", "1", "--width", "4", "--height", "4", "--no-progress"]


def test_mode_and_checkpoint_have_help(capsys):
    with pytest.raises(SystemExit):
        _parser().parse_args(["render", "--help"])
    out = " ".join(capsys.readouterr().out.split())
    assert "exact: the SRE path tree" in out and "a cache checkpoint from 'nlnrc-style train'" in out


def test_a_config_name_resolves_from_any_folder(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # no configs/ here: the repository's configs/ is found
    assert main(["render", "environment", "--out", str(tmp_path / "e.exr")] + SMALL) == 0
    rep = json.loads((tmp_path / "e.report.json").read_text())
    assert rep["config"].endswith("configs/environment.yaml")


def test_mode_exact_on_a_plain_scene_warns_once(tmp_path, capsys):
    assert main(["render", "cornell-box", "--mode", "exact", "--out", str(tmp_path / "a.exr")] + SMALL) == 0
    err = capsys.readouterr().err
    assert "warning: --mode exact on a scene without styles: rendered with the plain path tracer" in err
    assert "--mode exact" in json.loads((tmp_path / "a.report.json").read_text())["warnings"][-1]
    assert main(["render", "cornell-box", "--out", str(tmp_path / "b.exr")] + SMALL) == 0  # no --mode: no warning
    assert "--mode exact" not in capsys.readouterr().err


def test_unknown_plugin_lists_only_the_expected_kind(capsys):
    assert main(["render", "cornell-box", "--set", "sensor.type=radiancemeter"] + SMALL) == 2
    err = capsys.readouterr().err
    assert ("sensor.type: unknown sensor plugin 'radiancemeter' (sensor plugins: perspective, thinlens, "
            "orthographic)") in err
    assert "rectangle" not in err and "diffuse" not in err  # not every plugin of every kind


def test_compiling_kernels_is_said_before_the_bar(tmp_path, monkeypatch, capsys):
    import time as _time

    from nlnrc_style import render
    from nlnrc_style.integrators import path_wavefront

    args = ["render", "cornell-box", "--out", str(tmp_path / "k.exr"), "--spp", "1", "--width", "4", "--height", "4"]
    # An empty kernel cache: said at once, before the progress lines.
    monkeypatch.setenv("NUMBA_CACHE_DIR", str(tmp_path / "empty-cache"))
    assert main(args) == 0
    err = capsys.readouterr().err
    assert render.COMPILE_NOTICE in err and err.index(render.COMPILE_NOTICE) < err.index("render cornell-box.yaml:")
    # A warm cache and a slow warm-up (a kernel not cached yet): said after a while.
    monkeypatch.setattr(render, "kernel_cache_is_cold", lambda: False)
    monkeypatch.setattr(render, "COMPILE_NOTICE_AFTER", 0.05)
    orig = path_wavefront.PathTracer.warm_up
    monkeypatch.setattr(path_wavefront.PathTracer, "warm_up", lambda self: (_time.sleep(0.3), orig(self))[1])
    assert main(args + ["--no-progress"]) == 0
    assert render.COMPILE_NOTICE in capsys.readouterr().err
    # Fast warm-up from a warm cache: nothing said.
    monkeypatch.setattr(path_wavefront.PathTracer, "warm_up", orig)
    monkeypatch.setattr(render, "COMPILE_NOTICE_AFTER", 5.0)
    assert main(args + ["--no-progress"]) == 0
    assert render.COMPILE_NOTICE not in capsys.readouterr().err


def test_memory_estimate_and_available_memory():
    from nlnrc_style import render

    # Measured: ~217 B per pixel at 2048^2 (film sums, images, EXR/PNG); 16384^2 needs ~55 GiB.
    assert 50 * 2**30 < render.estimate_memory(16384, 16384, 1, "plain") < 65 * 2**30
    assert render.estimate_memory(1024, 1024, 1, "exact") > render.estimate_memory(1024, 1024, 1, "plain")
    have = render.available_memory()
    assert have is None or have > 0


def test_a_render_within_memory_is_not_refused(tmp_path, monkeypatch):
    from nlnrc_style import render

    monkeypatch.setattr(render, "available_memory", lambda: 1 << 30)
    assert main(["render", "cornell-box", "--out", str(tmp_path / "m.exr")] + SMALL) == 0
    monkeypatch.setattr(render, "available_memory", lambda: None)  # the system does not say: no check
    assert main(["render", "cornell-box", "--out", str(tmp_path / "n.exr")] + SMALL) == 0


def test_a_long_render_says_its_expected_time(tmp_path, monkeypatch, capsys):
    from nlnrc_style import render
    from nlnrc_style.integrators import path_wavefront

    monkeypatch.setattr(path_wavefront, "PART", 64)
    monkeypatch.setattr(render, "EXPECTED_TIME_WINDOW", 0.0)
    monkeypatch.setattr(render, "EXPECTED_TIME_AFTER", 0.0)
    assert main(["render", "cornell-box", "--spp", "16", "--width", "16", "--height", "16", "--out",
                 str(tmp_path / "t.exr"), "--no-progress"]) == 0
    err = capsys.readouterr().err
    assert err.count("expected time: about ") == 1 and "more for 4,096 samples" in err
    monkeypatch.setattr(render, "EXPECTED_TIME_AFTER", 1e9)  # short renders say nothing
    assert main(["render", "cornell-box", "--spp", "16", "--width", "16", "--height", "16", "--out",
                 str(tmp_path / "u.exr"), "--no-progress"]) == 0
    assert "expected time" not in capsys.readouterr().err


def _enospc_under(folder, fn):
    import errno
    import os

    def writer(path, *a, **kw):
        if os.path.abspath(path).startswith(str(folder)):
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))
        return fn(path, *a, **kw)

    return writer


def test_a_write_failing_at_the_end_keeps_the_render_elsewhere(tmp_path, monkeypatch, capsys):
    import os
    import tempfile

    from nlnrc_style import render

    out_dir, tmp = tmp_path / "out", tmp_path / "tmp"
    tmp.mkdir()
    out_dir.mkdir()
    (out_dir / "o.exr").write_bytes(b"an earlier render")  # kept as it was, not mixed with the new run
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))
    monkeypatch.setattr(render, "write_png", _enospc_under(out_dir, render.write_png))  # the disk fills up
    assert main(["render", "cornell-box", "--out", str(out_dir / "o.exr")] + SMALL) == 1
    assert os.listdir(out_dir) == ["o.exr"] and (out_dir / "o.exr").read_bytes() == b"an earlier render"
    err = capsys.readouterr().err.strip().splitlines()[-1]  # (after a compile notice on a cold cache)
    (rescue,) = tmp.iterdir()
    assert err == (f"nlnrc-style: error: could not write {out_dir / 'o.png'} (No space left on device); "
                   f"the render is in {rescue}{os.sep} instead")
    assert sorted(os.listdir(rescue)) == ["o.config.yaml", "o.exr", "o.png", "o.report.json"]
    assert json.loads((rescue / "o.report.json").read_text())["outputs"]["exr"] == str(rescue / "o.exr")
    assert not any(p.name.startswith(".tmp-") for p in out_dir.iterdir())


def test_a_run_folder_that_cannot_be_made_at_the_end_keeps_the_render_elsewhere(tmp_path, monkeypatch, capsys):
    import errno
    import os
    import tempfile

    from nlnrc_style import render

    tmp = tmp_path / "tmp"
    tmp.mkdir()
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(tempfile, "tempdir", str(tmp))

    def gone(parent):
        raise OSError(errno.EROFS, os.strerror(errno.EROFS))

    monkeypatch.setattr(render, "new_run_dir", gone)  # the file system went read-only during the render
    assert main(["render", "cornell-box"] + SMALL) == 1
    (rescue,) = tmp.iterdir()
    assert capsys.readouterr().err.strip().splitlines()[-1] == (
        f"nlnrc-style: error: could not make a run folder in runs{os.sep} (Read-only file system); the render is in "
        f"{rescue}{os.sep} instead")
    assert sorted(os.listdir(rescue)) == ["config.yaml", "render.exr", "render.png", "report.json"]  # as a run folder
