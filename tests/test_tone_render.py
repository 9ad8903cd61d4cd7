"""Image-space tone in the renderer: lifted_s through the path tree and the cache, the anchor
prepass once per run, AOVs, config errors."""

from __future__ import annotations

import os

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.integrators import RenderStats
from nlnrc_style.render import RenderOptions, integrator_of, resolve_run

HERE = os.path.dirname(os.path.abspath(__file__))
CONFIGS = os.path.join(HERE, "..", "configs")


def run_of(name, width=64, height=48, spp=2, **over):
    return resolve_run(os.path.join(CONFIGS, name), RenderOptions(spp=spp, width=width, height=height, seed=1,
                                                                  overrides=over or None, progress=False))


def render(run, spp=2):
    run.run_prepass()
    it = integrator_of(run)
    return it, it.render(spp, run.seed, stats=RenderStats()).images()


def test_halftone_through_mirror_and_glass_uses_every_inversion_route():
    run = run_of("tone-halftone-mirror-glass.yaml")
    it, img = render(run)
    assert np.all(np.isfinite(img["rgb"]))
    # directly seen and camera-specular vertices in closed form, glossy ones by MLS
    assert img["tone_closed_form"].mean() > 0.05
    rep = it.styling.lifter.report()
    assert rep["methods"].get("closed_form", 0) > 0 and rep["methods"].get("mls_linear", 0) > 0
    # the coordinate of a directly seen styled vertex is its own film position (pinhole): over
    # pixels fully inverted in closed form, the mean lifted x is the mean film x of the pixel's
    # samples (the reconstruction filter's jitter of each camera key)
    from nlnrc_style import rng

    full = img["tone_closed_form"] == 1.0
    sc, spp = run.scene, 2
    pix = np.repeat(np.arange(sc.width * sc.height), spp)
    key = rng.path_keys(run.seed, pix, np.tile(np.arange(spp), sc.width * sc.height))
    fx = sc.camera.film_points(pix, rng.uniform(key, rng.DIM_FILM_X), rng.uniform(key, rng.DIM_FILM_Y))[:, 0]
    xs = fx.reshape(sc.height, sc.width, spp).mean(-1)
    assert full.sum() > 50
    assert np.abs(img["tone_s_x"][full] - xs[full]).max() < 1e-3


def test_tone_changes_the_styled_objects_and_not_the_sky():
    run = run_of("tone-halftone-mirror-glass.yaml", spp=2)
    _, img = render(run)
    plain = run_of("tone-halftone-mirror-glass.yaml", spp=2, **{"bindings": []})
    _, ref = render(plain)
    diff = np.abs(img["rgb"] - ref["rgb"]).sum(-1)
    names = [s.name for s in run.scene.shapes]
    ball = img["shape_id"] == names.index("ball")
    sky = img["shape_id"] < 0
    assert diff[ball].mean() > 0.05  # dots on the ball
    # camera rays that leave the scene are the same rays with the same environment light
    assert sky.sum() > 10 and diff[sky].max() == 0.0


def test_prepass_runs_once_and_is_shared():
    run = run_of("tone-halftone-mirror-glass.yaml")
    res = run.run_prepass()
    assert len(res) == 1 and run.styleset.anchors is next(iter(res.values()))
    assert run.run_prepass() is res


def test_cached_render_with_tone_has_lifted_s_as_a_cache_input():
    from cache.features import FeatureSpec

    run = run_of("tone-compare.yaml", width=24, height=18)
    spec = FeatureSpec.for_scene(run.scene, run.styleset)
    assert "lifted_s" in spec.names()
    plain = run_of("cel-compare.yaml", width=24, height=18)
    assert "lifted_s" not in FeatureSpec.for_scene(plain.scene, plain.styleset).names()


@pytest.mark.parametrize("key,value,msg", [
    ("tone.candidates", 0, "candidates"),
    ("tone.method", "cubic", "method"),
    ("tone.anchor_region", [0.5, 0, 0.4, 1], "anchor_region"),
    ("tone.bogus", 1, "bogus"),
])
def test_bad_tone_settings_fail_in_one_line(key, value, msg):
    with pytest.raises(ConfigError) as e:
        run_of("tone-halftone-mirror-glass.yaml", **{key: value})
    text = str(e.value)
    assert msg in text and "\n" not in text.strip()


def test_the_prepass_keeps_only_anchors_of_tone_styled_shapes_and_lifts_them_the_same():
    from nlnrc_style.tone.anchors import build_anchors
    from nlnrc_style.tone.lift import Lifter

    run = run_of("tone-halftone-mirror-glass.yaml")
    sc = run.scene
    keep = run.styleset.lifted_shapes()
    names = [s.name for s in sc.shapes]
    assert sorted(n for n, k in zip(names, keep, strict=True) if k) == ["ball", "box"]
    full = build_anchors(sc, run.tracer, run.cfg.tone)
    part = build_anchors(sc, run.tracer, run.cfg.tone, keep=keep)
    # the same prefix tree; only the anchors whose node ends on another shape are gone
    np.testing.assert_array_equal(full.child, part.child)
    last = np.full(full.n_nodes, -1)
    for n in range(full.n_nodes):
        for sh in np.nonzero(full.child[n] >= 0)[0]:
            last[full.child[n, sh]] = sh
    want = np.where(keep[np.maximum(last, 0)] & (last >= 0), full.node_count, 0)
    np.testing.assert_array_equal(part.node_count, want)
    assert 0 < len(part) < 0.7 * len(full)
    # vertices on the kept shapes lift to the same coordinates with either cache
    m = full.node_count > 0
    rows = np.nonzero(np.repeat(m & keep[np.maximum(last, 0)] & (full.node_depth >= 1), full.node_count))[0][::10]
    node = np.repeat(np.arange(full.n_nodes), full.node_count)[rows]
    x, xp = full.pos[rows] + 1e-3, full.prev[rows]
    wo = (xp - x) / np.linalg.norm(xp - x, axis=1, keepdims=True)
    tone = np.c_[node, np.zeros(len(rows), np.int64)]
    got = [Lifter(sc, a, run.cfg.tone).lift(x, wo, xp, wo, tone, full.s[rows], 1) for a in (full, part)]
    assert len(rows) > 20
    np.testing.assert_array_equal(got[0][0], got[1][0])
    np.testing.assert_array_equal(got[0][1], got[1][1])


def test_any_shape_keeps_its_anchors_when_a_global_style_reads_lifted_s():
    run = run_of("tone-halftone-mirror-glass.yaml", global_style="dots")
    assert run.styleset.lifted_shapes() is None
