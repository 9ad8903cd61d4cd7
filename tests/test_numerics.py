"""Numerical hard cases: scale, grazing rays, coincident and degenerate triangles, edges, NaN."""

import copy

import numpy as np
import pytest
from conftest import camera, cornell

from nlnrc_style.integrators import PathTracer, RenderStats
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.tracing import EmbreeTracer, spawn_origin


def render(scene, spp=None, seed=0):
    st = RenderStats()
    film = PathTracer(scene, EmbreeTracer(scene)).render(spp or scene.spp, seed, stats=st)
    return film.images(), st


def scaled_cornell(d, s):
    d = copy.deepcopy(d)
    for v in d.values():
        if isinstance(v, dict) and v.get("type") in ("rectangle", "cube"):
            tw = v["to_world"]
            v["to_world"] = [{"scale": s}] + (tw if isinstance(tw, list) else [tw])
    sen = d["sensor"]
    sen["to_world"]["lookat"]["origin"] = [0, 0, 3.9 * s]
    sen["near_clip"] = 0.001 * s
    sen["far_clip"] = 100.0 * s
    return d


@pytest.mark.slow
def test_scaled_scenes_give_the_same_image(cornell_dict):
    ref, _ = render(cornell(scaled_cornell(cornell_dict, 1.0), width=24, height=24, spp=16))
    for s in (1e-3, 1e4):
        img, st = render(cornell(scaled_cornell(cornell_dict, s), width=24, height=24, spp=16))
        assert st.nan_caught == 0 and np.all(np.isfinite(img["rgb"]))
        rel = np.abs(img["rgb"] - ref["rgb"]).mean() / ref["rgb"].mean()
        assert rel < 0.02, (s, rel)
        assert np.allclose(img["rgb"].mean(axis=(0, 1)), ref["rgb"].mean(axis=(0, 1)), rtol=0.01)
        assert np.allclose(img["depth"], ref["depth"] * s, rtol=1e-3, atol=1e-6 * s)


def test_grazing_camera_rays_give_finite_radiance():
    # A camera 1e-4 above a huge lit plane, looking almost along it.
    d = {"type": "scene", "sensor": camera([0, 1e-4, 0], [0, 1e-4 - 0.001, -10], fov=5, w=16, h=16, spp=8),
         "floor": {"type": "rectangle", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": -90}}, {"scale": 100}],
                   "bsdf": {"type": "roughconductor", "alpha": 0.05, "distribution": "ggx"}},
         "sky": {"type": "constant", "radiance": 1.0},
         "sun": {"type": "point", "position": [0, 5, -5], "intensity": 10.0}}
    img, st = render(load_scene_dict(d))
    assert st.nan_caught == 0 and np.all(np.isfinite(img["rgb"]))
    assert img["rgb"].max() > 0.0


def test_coincident_and_zero_area_triangles(tmp_path):
    mesh = tmp_path / "bad.obj"
    # Two coincident quads with opposite winding plus a zero-area sliver and a duplicate face.
    mesh.write_text("v -1 -1 0\nv 1 -1 0\nv 1 1 0\nv -1 1 0\nv 0 0 0\n"
                    "f 1 2 3\nf 1 3 4\nf 1 3 2\nf 1 4 3\nf 1 5 3\nf 1 2 3\n")
    d = {"type": "scene", "sensor": camera([0.3, 0.2, 2], [0, 0, 0], fov=60, w=16, h=16, spp=8),
         "m": {"type": "obj", "filename": str(mesh), "bsdf": {"type": "twosided", "bsdf": {"type": "diffuse"}}},
         "twin": {"type": "rectangle", "bsdf": {"type": "plastic"}},
         "sky": {"type": "constant", "radiance": 1.0}}
    s = load_scene_dict(d)
    assert s.dropped_triangles == 1
    img, st = render(s)
    assert st.nan_caught == 0 and np.all(np.isfinite(img["rgb"]))
    assert img["rgb"].min() > 0.0  # no black acne from self-intersection of the coincident faces


def test_rays_starting_on_edges_and_vertices_escape_a_convex_shape(rng):
    d = {"type": "scene", "sensor": camera([0, 0, 5], [0, 0, 0]),
         "c": {"type": "cube", "to_world": {"scale": 0.5}}}
    s = load_scene_dict(d)
    tr = EmbreeTracer(s)
    n = 20000
    # Points on edges: two coordinates at +-0.5, one free; vertices: all three at +-0.5.
    p = rng.choice([-0.5, 0.5], size=(n, 3))
    free = rng.integers(0, 3, n)
    on_edge = rng.random(n) < 0.7
    p[np.arange(n)[on_edge], free[on_edge]] = rng.uniform(-0.5, 0.5, on_edge.sum())
    # Directions leaving every face the point lies on.
    w = np.abs(rng.normal(size=(n, 3))) * np.sign(p) + 1e-3 * np.sign(p)
    w[np.arange(n)[on_edge], free[on_edge]] = rng.normal(size=on_edge.sum())
    w /= np.linalg.norm(w, axis=1, keepdims=True)
    # Spawn from the face whose normal is most aligned with the direction.
    ng = np.zeros((n, 3))
    ax = np.argmax(np.abs(p) * (np.abs(p) > 0.4999) * np.abs(w), axis=1)
    ng[np.arange(n), ax] = np.sign(p[np.arange(n), ax])
    o = spawn_origin(p, ng, w, s.extent)
    h = tr.intersect(o, w)
    assert np.mean(h.tri >= 0) < 1e-3


def test_non_finite_samples_are_caught_and_counted(cornell_dict, monkeypatch):
    s = cornell(cornell_dict, width=4, height=4, spp=2)
    pt = PathTracer(s, EmbreeTracer(s))
    orig = pt.plain.trace_part

    def poisoned(paths, m, tmax32, L, *args, **kw):
        rows = paths.idx[:m].copy()  # the part's rows of L (compacted in place while tracing)
        out = orig(paths, m, tmax32, L, *args, **kw)
        L[rows[::5]] = np.nan
        return out

    monkeypatch.setattr(pt.plain, "trace_part", poisoned)
    st = RenderStats()
    img = pt.render(2, 0, stats=st).images()
    assert st.nan_caught == len(range(0, 32, 5))
    assert np.all(np.isfinite(img["rgb"]))
