"""Reconstruction filters: the sampled film offsets follow each filter's profile, the kernels
place samples where the numpy twin says, and the loader reads Mitsuba's filters (gaussian by
default). Parity of the filtered images with Mitsuba's splatting: tests/test_mitsuba_parity.py
(``film-*`` cases)."""

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.scene.rfilter import ReconstructionFilter


def _scene(rfilter=None, width=8, height=6):
    film = {"type": "hdrfilm", "width": width, "height": height}
    if rfilter is not None:
        film["rfilter"] = rfilter
    return {"type": "scene", "sensor": {"type": "perspective", "fov": 40, "film": film},
            "s": {"type": "sphere", "radius": 0.5, "center": [0, 0, 3]},
            "l": {"type": "point", "position": [0, 2, 0], "intensity": 1.0}}


@pytest.mark.parametrize("f", [ReconstructionFilter(), ReconstructionFilter("gaussian", 1.2, 0.3),
                               ReconstructionFilter("tent", 1.0, 0.0), ReconstructionFilter("tent", 2.5, 0.0),
                               ReconstructionFilter("box", 1.5, 0.0)], ids=lambda f: f"{f.name}-{f.radius}")
def test_offsets_follow_the_filter_profile(f):
    """Histogram of the offsets of 2M stratified uniforms against the normalised profile: the
    density matches bin by bin and nothing falls outside the support."""
    u = (np.arange(2_000_000) + 0.5) / 2_000_000
    x = f.jitter(u) - 0.5
    assert x.min() >= -f.radius - 1e-12 and x.max() <= f.radius + 1e-12
    edges = np.linspace(-f.radius, f.radius, 81)
    hist = np.histogram(x, edges)[0] / len(x) / np.diff(edges)
    # Midpoint sums: the weights are steps.
    fine = -f.radius + (np.arange(200_000) + 0.5) * (2 * f.radius / 200_000)
    w = f.eval(fine)
    want = w.reshape(80, -1).mean(1) / w.mean() / (2 * f.radius)
    assert np.abs(hist - want).max() < 2e-3 * want.max(), (hist, want)
    # Symmetric about the pixel centre, and its variance is the weights'.
    assert abs(x.mean()) < 1e-6
    assert np.isclose(np.mean(x * x), np.sum(fine ** 2 * w) / w.sum(), rtol=1e-3)


def test_gaussian_is_mitsubas_windowed_profile():
    f = ReconstructionFilter()
    assert (f.radius, f.stddev) == (2.0, 0.5)
    x = np.array([0.0, 0.5, 1.0, 1.99, 2.0, 2.5])
    assert np.allclose(f.profile(x), np.maximum(0.0, np.exp(-2.0 * x * x) - np.exp(-8.0)))
    assert f.profile(np.array([2.0]))[0] == 0.0


@pytest.mark.parametrize("d", [{"type": "gaussian"}, {"type": "gaussian", "stddev": 0.8}, {"type": "tent"},
                               {"type": "tent", "radius": 1.5}, {"type": "box"}], ids=lambda d: str(d))
def test_weights_are_mitsubas_discretised_filter(d):
    """eval is what Mitsuba's splatting weighs with (its eval_discretized), to its float32."""
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    ref = mi.load_dict(d)
    ours = load_scene_dict(_scene(d)).camera.rfilter
    # Offsets inside the steps (not on their edges, where float32 rounding picks a side).
    r = ours.radius
    x = (np.arange(0, 40 * 31) + 0.37) * r / (40 * 31) * 1.05
    want = np.array([ref.eval_discretized(float(v)) for v in x])
    assert np.allclose(ours.eval(x), want, atol=2e-3 if d["type"] == "gaussian" else 1e-6)


def test_pixel_box_keeps_the_uniform():
    """The box of radius 1/2 is uniform in the pixel: the offset is the uniform itself (so renders
    with a box filter are bit-identical to those before filters were sampled)."""
    f = ReconstructionFilter("box", 0.5, 0.0)
    u = np.random.default_rng(1).random(1000)
    assert f.is_pixel_box and len(f.table) == 0 and np.array_equal(f.jitter(u), u)


@pytest.mark.parametrize("rfilter", [None, {"type": "gaussian", "stddev": 0.8}, {"type": "tent"},
                                     {"type": "box"}])
def test_kernel_camera_rays_land_where_the_filter_puts_them(rfilter):
    """Each camera ray of the compiled kernel is the numpy camera's ray through
    :meth:`Camera.film_points` of its key's film uniforms (the filter's jitter)."""
    from nlnrc_style import rng
    from nlnrc_style.integrators.base import camera_rays
    from nlnrc_style.integrators.stats import RenderStats

    sc = load_scene_dict(_scene(rfilter))
    cam = sc.camera
    spp = 4
    flat = np.arange(sc.width * sc.height * spp)
    o, d, _, _, _, key = camera_rays(sc, flat, spp, 3, RenderStats())
    pix = flat // spp
    s = cam.film_points(pix, rng.uniform(key, rng.DIM_FILM_X), rng.uniform(key, rng.DIM_FILM_Y))
    o_ref, d_ref, _ = cam.generate_rays(s[:, 0] / sc.width, s[:, 1] / sc.height, None)
    assert np.allclose(d, d_ref, atol=1e-12) and np.allclose(o, o_ref, atol=1e-12)
    # Film points spread as the filter says: beyond the pixel for gaussian and tent.
    off = s - np.stack([pix % sc.width, pix // sc.width], 1) - 0.5
    r = cam.rfilter.radius
    assert np.abs(off).max() <= r + 1e-9
    assert (np.abs(off).max() > 0.5) == (not cam.rfilter.is_pixel_box)


def test_loader_reads_mitsubas_filters():
    assert load_scene_dict(_scene()).camera.rfilter == ReconstructionFilter("gaussian", 2.0, 0.5)
    assert load_scene_dict(_scene({"type": "gaussian", "stddev": 0.25})).camera.rfilter.radius == 1.0
    assert load_scene_dict(_scene({"type": "tent", "radius": 1.5})).camera.rfilter == \
        ReconstructionFilter("tent", 1.5, 0.0)
    assert load_scene_dict(_scene({"type": "box"})).camera.rfilter.is_pixel_box
    s = load_scene_dict(_scene({"type": "lanczos"}))
    assert s.camera.rfilter == ReconstructionFilter() and any("negative lobes" in w for w in s.warnings)


@pytest.mark.parametrize("rfilter,match", [
    ({"type": "gaussian", "stddev": -1.0}, r"sensor\.film\.rfilter\.stddev.*must be"),
    ({"type": "gaussian", "stddev": 0.0}, r"sensor\.film\.rfilter\.stddev"),
    ({"type": "tent", "radius": "wide"}, r"sensor\.film\.rfilter\.radius"),
    ({"type": "gaussian", "radius": 2.0}, r"unknown parameter 'radius' of plugin 'gaussian' \(allowed: stddev\)"),
    ({"type": "box", "radius": 1.0}, r"unknown parameter 'radius' of plugin 'box' \(allowed: none\)"),
    ({"type": "sinc"}, r"unknown"),
])
def test_bad_filters_fail_in_one_line(rfilter, match):
    with pytest.raises(ConfigError, match=match) as e:
        load_scene_dict(_scene(rfilter))
    assert "\n" not in str(e.value)


def test_filter_is_cut_to_the_film_at_its_border():
    """Near the border, offsets stay on the film and follow the profile restricted to it (the
    weighting Mitsuba's splatting gives a border pixel); inside, the whole profile."""
    f = ReconstructionFilter()
    u = (np.arange(400_000) + 0.5) / 400_000
    for cell, size in ((0, 10), (1, 10), (9, 10), (4, 10), (0, 1)):
        x = f.jitter(u, np.full(len(u), cell), size) - 0.5  # from the pixel's centre
        lo, hi = max(-0.5 - cell, -2.0), min(size - 0.5 - cell, 2.0)
        assert x.min() >= lo - 1e-9 and x.max() <= hi + 1e-9
        fine = lo + (np.arange(100_000) + 0.5) * ((hi - lo) / 100_000)
        w = f.eval(fine)
        assert np.isclose(x.mean(), np.sum(fine * w) / w.sum(), atol=2e-4), (cell, size)
    assert np.array_equal(f.jitter(u, np.full(len(u), 4), 10), f.jitter(u))
