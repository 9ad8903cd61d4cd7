"""One precedence for image size and samples, highest first: --spp / --width / --height, then
--set (on the scene or on a run config's render.*), then the config's values (a run config's
render.spp/width/height over its scene's own). A --set that is overridden warns."""

import json

import pytest

from nlnrc_style.resolved_run import RenderOptions, resolve_run
from training.cli import main


def _prep(config, **kw):
    return resolve_run(config, RenderOptions(**kw)).scene


def _override_warnings(scene):
    return [w for w in scene.warnings if "is overridden by" in w]


def test_set_on_the_scene_beats_the_run_configs_render_size():
    """The README's example: hatching.yaml has render: {width: 128, height: 128}."""
    s = _prep("configs/hatching.yaml", overrides={"scene.sensor.film.width": 256})
    assert (s.width, s.height, s.spp) == (256, 128, 16)
    assert _override_warnings(s) == []
    s = _prep("configs/hatching.yaml", overrides={"scene.sensor.sampler.sample_count": 3})
    assert s.spp == 3


def test_cli_flags_beat_set_and_say_so():
    s = _prep("configs/hatching.yaml", width=64, spp=2, overrides={"scene.sensor.film.width": 256,
                                                                   "scene.sensor.sampler.sample_count": 3})
    assert (s.width, s.height, s.spp) == (64, 128, 2)
    assert sorted(_override_warnings(s)) == ["--set scene.sensor.film.width=256 is overridden by --width 64",
                                             "--set scene.sensor.sampler.sample_count=3 is overridden by --spp 2"]
    s = _prep("cornell-box", height=8, overrides={"sensor.film.height": 32, "sensor.film.width": 20})
    assert (s.width, s.height) == (20, 8)
    assert _override_warnings(s) == ["--set sensor.film.height=32 is overridden by --height 8"]


def test_set_render_size_against_set_on_the_scene_and_flags():
    s = _prep("configs/hatching.yaml", overrides={"render.width": 100})
    assert s.width == 100 and _override_warnings(s) == []
    s = _prep("configs/hatching.yaml", overrides={"render.width": 100, "scene.sensor.film.width": 256})
    assert s.width == 256
    assert _override_warnings(s) == ["--set render.width=100 is overridden by --set scene.sensor.film.width=256"]
    s = _prep("configs/hatching.yaml", width=32, overrides={"render.width": 100})
    assert s.width == 32 and _override_warnings(s) == ["--set render.width=100 is overridden by --width 32"]


def test_whole_film_set_and_inline_scene(tmp_path):
    s = _prep("configs/hatching.yaml", width=16,
              overrides={"scene.sensor.film": {"type": "hdrfilm", "width": 40, "height": 30}})
    assert (s.width, s.height) == (16, 30)
    assert _override_warnings(s) == ["--set scene.sensor.film.width=40 is overridden by --width 16"]
    cfg = tmp_path / "run.yaml"
    cfg.write_text("""
scene:
  type: scene
  cam: {type: perspective, fov: 40, myfilm: {type: hdrfilm, width: 50, height: 50}}
  ball: {type: sphere}
  light: {type: point, position: [0, 2, 2]}
render: {width: 20, height: 10}
""")
    s = _prep(str(cfg))
    assert (s.width, s.height) == (20, 10)
    s = _prep(str(cfg), overrides={"scene.cam.myfilm.width": 12})
    assert (s.width, s.height) == (12, 10) and _override_warnings(s) == []
    s = _prep(str(cfg), width=8, overrides={"scene.cam.myfilm.width": 12})
    assert s.width == 8 and _override_warnings(s) == ["--set scene.cam.myfilm.width=12 is overridden by --width 8"]


def test_overridden_set_warns_on_stderr_and_in_the_report(tmp_path, capsys):
    out = tmp_path / "o.exr"
    assert main(["render", "cornell-box", "--set", "sensor.film.width=32", "--width", "6", "--height", "4",
                 "--spp", "1", "--out", str(out), "--no-progress"]) == 0
    msg = "--set sensor.film.width=32 is overridden by --width 6"
    err = capsys.readouterr().err
    assert err.count(msg) == 1 and f"warning: {msg}\n" in err
    rep = json.loads((tmp_path / "o.report.json").read_text())
    assert rep["width"] == 6 and msg in rep["warnings"]


@pytest.mark.parametrize("flag", ["--width", "--height", "--spp"])
def test_flags_without_set_do_not_warn(flag):
    s = _prep("configs/hatching.yaml", **{flag[2:]: 5})
    assert getattr(s, flag[2:]) == 5 and _override_warnings(s) == []


def test_resolved_run_config_records_the_size_rendered():
    opts = RenderOptions(overrides={"scene.sensor.film.width": 256})
    resolved = resolve_run("configs/hatching.yaml", opts).resolved
    assert resolved["run"]["render"]["width"] == 256 and resolved["scene"]["sensor"]["film"]["width"] == 256
