"""Mitsuba dicts load unchanged: a nested plugin object may have any key, its ``type`` says what it
is (film, sampler, rfilter, a shape's BSDF and emitter, twosided's BSDF)."""

import numpy as np
import pytest
import yaml

from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.loader import load_scene_dict, sensor_child

# The complete-scene example of Mitsuba 3's "Dictionary-based scene format" documentation
# (docs/src/key_topics/scene_format.rst), written as YAML: its to_world, a
# mi.ScalarTransform4f.look_at(origin=[1, 1, 1], target=[0, 0, 0], up=[0, 0, 1]), is the step.
DOCS_EXAMPLE = """
type: scene
myintegrator:
  type: path
mysensor:
  type: perspective
  near_clip: 1.0
  far_clip: 1000.0
  to_world: {lookat: {origin: [1, 1, 1], target: [0, 0, 0], up: [0, 0, 1]}}
  myfilm:
    type: hdrfilm
    rfilter:
      type: box
    width: 1024
    height: 768
  mysampler:
    type: independent
    sample_count: 4
myemitter:
  type: constant
myshape:
  type: sphere
  mybsdf:
    type: diffuse
    reflectance:
      type: rgb
      value: [0.8, 0.1, 0.1]
"""


def _check_docs_scene(s):
    assert (s.width, s.height, s.spp) == (1024, 768, 4)
    cam = s.camera
    assert cam.near_clip == 1.0 and cam.far_clip == 1000.0
    assert np.allclose(cam.origin, [1, 1, 1]) and np.allclose(cam.forward, -np.ones(3) / np.sqrt(3))
    assert len(s.shapes) == 1 and s.shapes[0].name == "myshape"
    # The BSDF nested as 'mybsdf' is the sphere's (red), not the default diffuse; it gets
    # Mitsuba's implicit id, the path of keys.
    assert s.materials.names == ["myshape.mybsdf"]
    assert s.env is not None and np.allclose(s.env.radiance, 1.0)
    assert s.warnings == []


def test_docs_complete_scene_example_loads_unchanged():
    _check_docs_scene(load_scene_dict(yaml.safe_load(DOCS_EXAMPLE)))


def test_docs_example_as_mitsubas_python_dict():
    """The same dict as the docs write it, with a Mitsuba transform object for to_world."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    d = yaml.safe_load(DOCS_EXAMPLE)
    d["mysensor"]["to_world"] = mi.ScalarTransform4f.look_at(origin=[1, 1, 1], target=[0, 0, 0], up=[0, 0, 1])
    _check_docs_scene(load_scene_dict(d))
    assert isinstance(d["mysensor"]["to_world"], type(mi.ScalarTransform4f.look_at(
        origin=[1, 1, 1], target=[0, 0, 0], up=[0, 0, 1])))  # the caller's dict is not modified
    mi.load_dict(d)  # and Mitsuba takes it as it is


def _scene(**objs):
    d = {"type": "scene", "cam": {"type": "perspective", "fov": 40,
                                  "to_world": {"lookat": {"origin": [0, 0, 4], "target": [0, 0, 0]}}},
         "light": {"type": "point", "position": [0, 2, 2]}}
    d.update(objs)
    return d


def test_any_key_for_nested_bsdfs_emitters_and_film_parts():
    d = _scene(
        floor={"type": "rectangle", "glow": {"type": "area", "radiance": 2.0},
               "surface": {"type": "twosided", "front": {"type": "diffuse", "reflectance": 0.25}}},
        ball={"type": "sphere", "radius": 0.5, "paint": {"type": "ref", "id": "gold"}},
        gold={"type": "conductor", "material": "Au"})
    d["cam"]["film_a"] = {"type": "hdrfilm", "width": 12, "height": 10,
                          "filter": {"type": "tent", "radius": 1.5}}
    d["cam"]["smp"] = {"type": "independent", "sample_count": 3}
    s = load_scene_dict(d)
    assert (s.width, s.height, s.spp) == (12, 10, 3)
    assert not s.warnings and (s.camera.rfilter.name, s.camera.rfilter.radius) == ("tent", 1.5)
    floor, ball = (next(sh for sh in s.shapes if sh.name == n) for n in ("floor", "ball"))
    assert s.materials.names[floor.material] == "floor.surface" and s.materials.twosided[floor.material]
    assert floor.emitter >= 0 and np.allclose(s.emitters[floor.emitter].radiance, 2.0)
    assert s.materials.names[ball.material] == "gold"


@pytest.mark.parametrize("objs,cam,match", [
    ({"s": {"type": "sphere", "a": {"type": "diffuse"}, "b": {"type": "diffuse"}}}, {},
     r"s\.b: more than one BSDF in 'sphere' \('a' and 'b'\)"),
    ({"s": {"type": "sphere", "e1": {"type": "area", "radiance": 1}, "e2": {"type": "area", "radiance": 1}}}, {},
     r"s\.e2: more than one emitter in 'sphere'"),
    ({"s": {"type": "sphere", "thing": {"type": "bitmap", "filename": "x.png"}}}, {},
     r"s\.thing: unknown plugin 'bitmap' nested in 'sphere' \(allowed here: BSDF .*; emitter area\)"),
    ({"s": {"type": "sphere", "bsdf": "white"}}, {}, r"s\.bsdf: expected a BSDF object"),
    ({"s": {"type": "sphere"}}, {"f1": {"type": "hdrfilm"}, "f2": {"type": "hdrfilm"}},
     r"cam\.f2: more than one film in 'perspective'"),
    ({"s": {"type": "sphere"}}, {"film": {"type": "hdrfilm", "width": 0}}, r"cam\.film\.width: must be >= 1"),
    ({"s": {"type": "sphere"}}, {"myfilm": {"type": "hdrfilm", "width": 0}}, r"cam\.myfilm\.width: must be >= 1"),
    ({"s": {"type": "sphere", "bsdf": {"type": "twosided", "a": {"type": "diffuse"}, "b": {"type": "diffuse"}}}},
     {}, r"s\.bsdf\.b: twosided with a second \(back-side\) BSDF is not supported"),
    ({"s": {"type": "sphere", "bsdf": {"type": "twosided"}}}, {}, r"s\.bsdf: twosided needs a nested BSDF"),
])
def test_nested_object_errors_name_the_key(objs, cam, match):
    d = _scene(**objs)
    d["cam"].update(cam)
    with pytest.raises(ConfigError, match=match):
        load_scene_dict(d)


def test_sensor_child_finds_film_and_sampler_by_type():
    sensor = {"type": "perspective", "myfilm": {"type": "hdrfilm"}, "mysampler": {"type": "stratified"}}
    assert sensor_child(sensor, "film") is sensor["myfilm"]
    assert sensor_child(sensor, "sampler") is sensor["mysampler"]
    bare = {"type": "perspective"}
    assert sensor_child(bare, "film") == {"type": "hdrfilm"} and bare["film"] == {"type": "hdrfilm"}


def test_cli_spp_and_size_reach_a_film_and_sampler_under_other_keys():
    from nlnrc_style.render import RenderOptions, apply_cli_overrides

    d = apply_cli_overrides(yaml.safe_load(DOCS_EXAMPLE), RenderOptions(spp=2, width=16, height=12), "x.yaml")
    assert "film" not in d["mysensor"] and "sampler" not in d["mysensor"]  # no second film or sampler
    s = load_scene_dict(d)
    assert (s.width, s.height, s.spp) == (16, 12, 2)
