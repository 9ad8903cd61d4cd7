"""Analytic scenes, parity with the one-path reference, determinism, Mitsuba conventions."""

import numpy as np
import pytest
from conftest import camera, cornell

from nlnrc_style.integrators import PathTracer, RenderStats, render_reference_paths
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.tracing import EmbreeTracer


def render(scene, spp=None, seed=0, batch=1 << 18, threads=None):
    st = RenderStats()
    film = PathTracer(scene, EmbreeTracer(scene, threads=threads), batch_size=batch).render(
        spp or scene.spp, seed, stats=st)
    return film.images(), st


def test_emitter_seen_directly_is_its_radiance():
    d = {"type": "scene", "sensor": camera([0, 0, 1], [0, 0, 0], fov=30, spp=4),
         "wall": {"type": "rectangle", "to_world": {"scale": 5},
                  "emitter": {"type": "area", "radiance": [1.0, 2.0, 3.0]}},
         "integrator": {"type": "path", "max_depth": 1}}
    img, st = render(load_scene_dict(d))
    assert np.allclose(img["rgb"], [1.0, 2.0, 3.0], rtol=1e-6)
    # Seen from behind, a one-sided emitter is black.
    d["sensor"] = camera([0, 0, -1], [0, 0, 0], fov=30, spp=4)
    img, _ = render(load_scene_dict(d))
    assert np.all(img["rgb"] == 0.0)


@pytest.mark.parametrize("albedo", [1.0, 0.5])
def test_furnace_sphere_in_constant_environment(albedo):
    """A diffuse sphere of albedo a under a constant sky of radiance 1 has radiance a everywhere."""
    d = {"type": "scene", "sensor": camera([0, 0, 3], [0, 0, 0], fov=15, w=8, h=8, spp=512),
         "sky": {"type": "constant", "radiance": 1.0},
         "ball": {"type": "sphere", "radius": 1.0, "bsdf": {"type": "diffuse", "reflectance": albedo}},
         "integrator": {"type": "path", "max_depth": -1}}
    img, st = render(load_scene_dict(d))
    rgb = img["rgb"]
    assert np.all(img["shape_id"] == 0)  # the sphere fills the view
    assert abs(rgb.mean() - albedo) < 0.005 * albedo
    assert np.all(np.abs(rgb - albedo) < 0.1 * albedo)
    assert st.nan_caught == 0


@pytest.mark.parametrize("max_depth", [1, 2, 5, -1])
def test_known_answer_interior(max_depth):
    """Inside a closed emissive diffuse box: L = Le * sum_{k < max_depth} rho^k (Le/(1-rho) unbounded)."""
    rho, le = 0.5, 0.3
    d = {"type": "scene", "sensor": camera([0, 0, 0], [0, 0, -1], fov=60, w=8, h=8, spp=256),
         "box": {"type": "cube", "flip_normals": True, "bsdf": {"type": "diffuse", "reflectance": rho},
                 "emitter": {"type": "area", "radiance": le}},
         "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": 100}}
    img, _ = render(load_scene_dict(d))
    m = max_depth if max_depth > 0 else 200
    expected = le * (1 - rho**m) / (1 - rho)
    assert abs(img["rgb"].mean() - expected) < 0.01 * expected


def test_wavefront_matches_one_path_reference(cornell_dict):
    s = cornell(cornell_dict, width=6, height=6, spp=3, rr_depth=2)
    tr = EmbreeTracer(s)
    pt = PathTracer(s, tr)
    pt.stats = RenderStats()
    flat = np.arange(6 * 6 * 3)
    wave = pt.trace_samples(flat, 3, 11)[0]
    ref = render_reference_paths(s, tr, flat, 3, 11)
    assert np.count_nonzero(ref) > 0.5 * ref.size
    assert np.allclose(wave, ref, rtol=1e-9, atol=1e-12)


@pytest.mark.parametrize("cfg", ["glass", "glossy", "dof"])
def test_wavefront_matches_reference_on_configs(cfg):
    from nlnrc_style.scene.loader import load_scene_file

    s = load_scene_file(f"configs/{cfg}.yaml", {"sensor.film.width": 5, "sensor.film.height": 4})
    tr = EmbreeTracer(s)
    pt = PathTracer(s, tr)
    pt.stats = RenderStats()
    flat = np.arange(5 * 4 * 2)
    assert np.allclose(pt.trace_samples(flat, 2, 5)[0], render_reference_paths(s, tr, flat, 2, 5),
                       rtol=1e-9, atol=1e-12)


def test_output_does_not_depend_on_batch_size_or_threads(cornell_dict):
    s = cornell(cornell_dict, width=12, height=10, spp=8)
    a, _ = render(s, batch=1 << 18, threads=2)
    b, _ = render(s, batch=48, threads=1)
    c, _ = render(s, batch=1000, threads=2)
    for k in a:
        assert np.array_equal(a[k], b[k]), k
        assert np.array_equal(a[k], c[k]), k
    d, _ = render(s, seed=1)
    assert not np.array_equal(a["rgb"], d["rgb"])


def test_cornell_box_conventions(cornell_dict):
    """Red wall on the left, green on the right, light at the top; AOVs are sane."""
    img, st = render(cornell(cornell_dict, width=32, height=32, spp=16))
    rgb = img["rgb"]
    left, right = rgb[12:20, :3].mean(axis=(0, 1)), rgb[12:20, -3:].mean(axis=(0, 1))
    assert left[0] > 2 * left[1] and right[1] > 2 * right[0]
    assert img["shape_id"][3, 16] == 2  # ceiling (shape 2) near the top centre
    assert np.all((img["albedo"] >= 0) & (img["albedo"] <= 1))
    n = img["normal"][16, 16]
    assert np.isclose(np.linalg.norm(n), 1.0, atol=1e-3)
    assert np.all(img["depth"][img["shape_id"] >= 0] > 0)
    assert st.rays["camera"] == 32 * 32 * 16 and st.rays["shadow"] > 0


def test_hide_emitters_and_max_depth_semantics(cornell_dict):
    s1 = cornell(cornell_dict, width=48, height=48, spp=4, max_depth=1)
    img, st = render(s1)
    # max_depth 1: only emitters seen directly; nothing else is traced.
    lit = img["rgb"].max(axis=2) > 0
    light = np.array([18.387, 13.9873, 6.75357], dtype=np.float32)
    assert np.all(img["rgb"][lit] <= light * (1 + 1e-6))  # edge pixels are partly covered
    full = np.all(np.isclose(img["rgb"], light), axis=2)
    assert full.any() and np.all(img["shape_id"][full] == 0)
    assert "shadow" not in st.rays and "bounce" not in st.rays
    s2 = cornell(cornell_dict, width=16, height=16, spp=8, max_depth=1, hide_emitters=True)
    assert np.all(render(s2)[0]["rgb"] == 0)


@pytest.mark.parametrize("shape", ["sphere", "mesh"])
def test_glass_ball_in_white_furnace_is_invisible(shape, tmp_path):
    """A smooth dielectric neither absorbs nor emits: under a constant sky of radiance 1 every
    path that leaves the ball sees 1, so the image is 1 everywhere (analytic sphere and mesh,
    wavefront and one-path reference). Rays that left the analytic sphere inwards used to hit it
    again at the spawn point, which rendered the ball dark."""
    import trimesh

    ball = {"type": "sphere", "radius": 1.0}
    if shape == "mesh":
        path = tmp_path / "ball.ply"
        trimesh.creation.icosphere(subdivisions=4).export(path)
        ball = {"type": "ply", "filename": str(path)}
    ball["bsdf"] = {"type": "dielectric", "int_ior": 1.5}
    d = {"type": "scene", "sensor": camera([0, 0, 3], [0, 0, 0], fov=25, w=8, h=8, spp=16),
         "sky": {"type": "constant", "radiance": 1.0}, "ball": ball,
         "integrator": {"type": "path", "max_depth": 64, "rr_depth": 64}}
    s = load_scene_dict(d)
    img, st = render(s)
    assert np.all(img["shape_id"] == 0)
    # Paths trapped longer than 64 segments by total internal reflection are the only loss.
    assert abs(img["rgb"].mean() - 1.0) < 0.01 and np.all(img["rgb"] > 0.9), img["rgb"].mean()
    tr = EmbreeTracer(s)
    flat = np.arange(0, 8 * 8 * 16, 37)
    ref = render_reference_paths(s, tr, flat, 16, 0)
    assert abs(ref.mean() - 1.0) < 0.02 and ref.min() > 0.5


def test_one_path_reference_refuses_textured_scenes():
    """The reference tracer reads constant material rows: a textured scene would be silently wrong."""
    d = {"type": "scene", "c": {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4}},
         "l": {"type": "constant"},
         "s": {"type": "sphere", "bsdf": {"type": "normalmap", "normalmap": [0.5, 0.5, 1.0],
                                          "bsdf": {"type": "diffuse"}}}}
    s = load_scene_dict(d)
    with pytest.raises(ValueError, match="does not look textures up"):
        render_reference_paths(s, EmbreeTracer(s), np.arange(4), 1)
