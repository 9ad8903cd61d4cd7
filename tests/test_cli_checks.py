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
    assert main(["render", "cornell-box", "--set", "sensor.type=orthographic"] + SMALL) == 2
    err = capsys.readouterr().err
    assert "sensor.type: unknown sensor plugin 'orthographic' (sensor plugins: perspective, thinlens)" in err
    assert "rectangle" not in err and "diffuse" not in err  # not every plugin of every kind
