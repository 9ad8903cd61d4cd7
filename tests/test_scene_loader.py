import copy
import os

import numpy as np
import pytest
import trimesh
from conftest import camera

from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.loader import load_scene_dict, load_scene_file
from nlnrc_style.scene.transforms import parse_transform


def base_scene(**objs):
    d = {"type": "scene", "sensor": camera([0, 0, 4], [0, 0, 0]),
         "light": {"type": "point", "position": [0, 2, 2], "intensity": 1.0}}
    d.update(objs)
    return d


def test_cornell_box_matches_mitsuba_geometry(cornell_dict):
    s = load_scene_dict(cornell_dict)
    assert len(s.shapes) == 8 and len(s.tri_shape) == 36
    assert s.materials.names == ["white", "green", "red"]
    light = s.shapes[0]
    # Mitsuba's light: translate(0, 0.99, 0.01) rotate_x(90) scale(0.23, 0.19, 0.19), facing down.
    p = s.tri_p[light.tri_start:light.tri_start + light.tri_count].reshape(-1, 3)
    assert np.allclose(p[:, 1], 0.99)
    assert np.allclose(sorted(set(np.round(p[:, 0], 6))), [-0.23, 0.23])
    assert np.allclose(sorted(set(np.round(p[:, 2], 6))), [0.01 - 0.19, 0.01 + 0.19])
    assert np.allclose(s.tri_ng[light.tri_start], [0, -1, 0])
    assert s.spp == 64 and s.width == 256 and s.integrator.max_depth == 8
    # Red wall (x = -1) faces +x, so it is seen on the left of the image.
    red = next(sh for sh in s.shapes if sh.name == "red-wall")
    assert np.allclose(s.tri_ng[red.tri_start], [1, 0, 0])


def test_transform_steps_compose_like_mitsuba():
    m = parse_transform([{"translate": [1, 2, 3]}, {"rotate": {"axis": [0, 1, 0], "angle": 90}}], "t")
    # Mitsuba: T().translate([1,2,3]).rotate([0,1,0],90) maps (1,0,0) to (1,2,2).
    assert np.allclose(m @ [1, 0, 0, 1], [1, 2, 2, 1])
    r = parse_transform({"rotate": {"axis": [0, 1, 0], "angle": 90}}, "t")
    assert np.allclose(r[:3, :3], [[0, 0, 1], [0, 1, 0], [-1, 0, 0]], atol=1e-12)
    flat = parse_transform(list(range(16)), "t")
    assert flat[1, 0] == 4 and flat[0, 3] == 3  # row-major
    la = parse_transform({"lookat": {"origin": [0, 0, 3.9], "target": [0, 0, 0], "up": [0, 1, 0]}}, "t")
    assert np.allclose(la, [[-1, 0, 0, 0], [0, 1, 0, 0], [0, 0, -1, 3.9], [0, 0, 0, 1]])


def test_mitsuba_keys_and_forms_load_unchanged():
    d = base_scene(
        s={"type": "sphere", "center": [0, 0, 0], "radius": 0.5,
           "bsdf": {"type": "roughconductor", "material": "Cu", "alpha_u": 0.1, "alpha_v": 0.3,
                    "distribution": "ggx"}},
        r={"type": "rectangle", "to_world": {"matrix": np.eye(4).tolist()}, "flip_normals": True,
           "bsdf": {"type": "twosided",
                    "bsdf": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.1, 0.2, 0.3]}}}})
    d["sensor"].update({"near_clip": 0.01, "far_clip": 100.0, "focus_distance": 5.0, "fov_axis": "smaller"})
    d["sensor"]["film"].update({"rfilter": {"type": "box"}, "pixel_format": "rgb", "component_format": "float32"})
    s = load_scene_dict(d)
    assert s.materials.twosided.tolist() == [False, True]
    assert s.shapes[1].flip and np.allclose(s.tri_ng[s.shapes[1].tri_start], [0, 0, -1])
    assert s.shapes[0].sphere[1] == pytest.approx(0.5)


def test_mesh_files_load_with_trimesh(tmp_path):
    box = trimesh.creation.box(extents=[1, 1, 1])
    for ext in ("obj", "ply", "stl", "glb"):
        path = tmp_path / f"box.{ext}"
        box.export(str(path))
        d = base_scene(m={"type": ext if ext != "glb" else "glb", "filename": str(path)})
        s = load_scene_dict(d)
        assert len(s.tri_shape) == 12, ext
        assert np.isclose(s.tri_area.sum(), 6.0), ext


def test_relative_mesh_paths_resolve_against_the_scene_file(tmp_path):
    os.makedirs(tmp_path / "m")
    trimesh.creation.box().export(str(tmp_path / "m" / "b.obj"))
    (tmp_path / "scene.yaml").write_text(
        "type: scene\nsensor: {type: perspective, fov: 40, film: {type: hdrfilm, width: 4, height: 4}}\n"
        "b: {type: obj, filename: m/b.obj}\n")
    s = load_scene_file(str(tmp_path / "scene.yaml"))
    assert len(s.tri_shape) == 12


@pytest.mark.parametrize("objs, match", [
    ({"m": {"type": "obj", "filename": "/nonexistent/x.obj"}}, r"m.filename: mesh file not found"),
    ({"m": {"type": "teapot"}}, r"m.type: unknown plugin 'teapot' \(a top-level object is a shape, an emitter"),
    ({"m": {"type": "sphere", "bsdf": {"type": "diffuse", "albedo": 0.5}}},
     r"m.bsdf.albedo: unknown parameter 'albedo' of plugin 'diffuse' \(allowed: reflectance\)"),
    ({"m": {"type": "sphere", "bsdf": {"type": "diffuse", "reflectance": 1.5}}},
     r"m.bsdf.reflectance: must be >= 0.0 and <= 1.0, got"),
    ({"m": {"type": "sphere", "radius": -1}}, r"m.radius: must be > 0"),
    ({"m": {"type": "rectangle", "to_world": {"scale": 0}}}, r"scale must not be 0"),
    ({"m": {"type": "rectangle", "to_world": {"matrix": [[float("nan")] * 4] * 4}}}, r"NaN"),
    ({"m": {"type": "rectangle", "bsdf": {"type": "ref", "id": "nope"}}}, r"unknown BSDF id 'nope'"),
    ({"m": {"type": "rectangle", "bsdf": {"type": "roughconductor", "alpha": 0}}}, r"alpha: must be > 0.0"),
    ({"m": {"type": "rectangle", "bsdf": {"type": "roughconductor", "distribution": "phong"}}},
     r"distribution: must be one of beckmann, ggx"),
    ({"m": {"type": "rectangle", "bsdf": {"type": "dielectric", "int_ior": "unobtainium"}}}, r"unknown IOR name"),
    ({"m": {"type": "rectangle", "emitter": {"type": "area"}}}, r"missing required parameter 'radiance'"),
])
def test_bad_scenes_fail_with_one_line(objs, match):
    with pytest.raises(ConfigError, match=match) as e:
        load_scene_dict(base_scene(**objs), source="bad.yaml")
    msg = str(e.value)
    assert "\n" not in msg and msg.startswith("bad.yaml: ")


def test_nan_and_degenerate_meshes(tmp_path):
    nanmesh = tmp_path / "nan.obj"
    nanmesh.write_text("v 0 0 0\nv 1 0 0\nv nan 1 0\nf 1 2 3\n")
    with pytest.raises(ConfigError, match="NaN or Inf vertex"):
        load_scene_dict(base_scene(m={"type": "obj", "filename": str(nanmesh)}))
    flat = tmp_path / "flat.obj"
    flat.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\n")
    with pytest.raises(ConfigError, match="degenerate geometry"):
        load_scene_dict(base_scene(m={"type": "obj", "filename": str(flat)}))
    mixed = tmp_path / "mixed.obj"
    mixed.write_text("v 0 0 0\nv 1 0 0\nv 2 0 0\nv 0 1 0\nf 1 2 3\nf 1 2 4\n")
    s = load_scene_dict(base_scene(m={"type": "obj", "filename": str(mixed)}))
    assert len(s.tri_shape) == 1 and s.dropped_triangles == 1


def test_sensor_errors():
    d = base_scene(m={"type": "sphere"})
    d2 = copy.deepcopy(d)
    d2["sensor"]["film"]["width"] = 0
    with pytest.raises(ConfigError, match=r"sensor.film.width: must be >= 1"):
        load_scene_dict(d2)
    d3 = copy.deepcopy(d)
    d3["sensor"]["type"] = "thinlens"
    with pytest.raises(ConfigError, match="thinlens needs 'aperture_radius'"):
        load_scene_dict(d3)
    d4 = copy.deepcopy(d)
    del d4["sensor"]
    with pytest.raises(ConfigError, match="no sensor"):
        load_scene_dict(d4)


def test_flat_triangles_are_marked_for_the_kernels():
    """Triangles with one unit normal at all three vertices skip normal interpolation; a smooth
    mesh (the torus' vertex normals) and the sphere keep it."""
    s = load_scene_file("configs/glossy.yaml")
    per_shape = {sh.name: s.tri_flat[sh.tri_start:sh.tri_start + sh.tri_count] for sh in s.shapes}
    assert per_shape["light"].all() and per_shape["room"].all() and per_shape["panel"].all()
    assert not per_shape["torus"].any() and not per_shape["ball"].any()
    n0 = s.tri_n[s.tri_flat, 0]
    assert np.allclose(np.linalg.norm(n0, axis=1), 1.0, atol=1e-12)


def test_shapes_without_a_bsdf_get_mitsubas_defaults():
    """A shape given no BSDF is diffuse 0.5, an area light given none is black (Mitsuba 3.9's
    ``shape.bsdf()``: a grey light reflects its surroundings' light, 1.35 % in a test scene)."""
    from nlnrc_style.scene.loader import load_scene_dict

    sc = load_scene_dict({"type": "scene", "c": {"type": "perspective"}, "a": {"type": "sphere"},
                          "l": {"type": "rectangle", "emitter": {"type": "area", "radiance": 1.0}}})
    a, light = (sc.shape_material[i] for i in range(2))
    assert sc.materials.names[a] == "__default_diffuse" and np.allclose(sc.mat_prm[a, :3], 0.5)
    assert sc.materials.names[light] == "__default_emitter" and np.allclose(sc.mat_prm[light, :3], 0.0)
