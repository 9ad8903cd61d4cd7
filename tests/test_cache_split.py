"""A cache that learns what light sampling leaves (``cache.split_direct``): the cached render adds
the vertex's emission and K light samples, the training targets drop them (nlnrc_style.integrators.nrc)."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import camera

from nlnrc_style.integrators import CachedIntegrator, NRCSampler, PathTreeIntegrator
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.styles import make_style
from nlnrc_style.styles.binding import BindingSpec, StyleSet
from nlnrc_style.tracing import EmbreeTracer


def lit_scene(max_depth, light, wall=False, glass=False):
    """A diffuse floor with a ball on it, a sky off, lit by ``light`` (a point or an area light);
    ``wall``: a bright wall behind them (more light by two bounces); ``glass``: a glass sphere
    beside the ball."""
    d = {"type": "scene", "sensor": camera([0, 1.2, 3.0], [0, 0, 0], fov=45, w=24, h=18, spp=1),
         "floor": {"type": "rectangle", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": -90}}, {"scale": 3}],
                   "bsdf": {"type": "diffuse", "reflectance": 0.6}},
         "ball": {"type": "sphere", "center": [0.2, 0.5, 0], "radius": 0.5,
                  "bsdf": {"type": "diffuse", "reflectance": [0.8, 0.3, 0.2]}},
         "integrator": {"type": "path", "max_depth": max_depth}}
    if glass:
        d["glass"] = {"type": "sphere", "center": [-0.9, 0.45, 0.4], "radius": 0.45,
                      "bsdf": {"type": "dielectric", "int_ior": 1.5}}
    if wall:
        d["wall"] = {"type": "rectangle", "to_world": [{"translate": [0, 1, -0.8]}, {"scale": 3}],
                     "bsdf": {"type": "diffuse", "reflectance": 0.9}}
    if light == "point":
        d["sun"] = {"type": "point", "position": [1.5, 3.0, 1.0], "intensity": 20.0}
    else:
        d["lamp"] = {"type": "rectangle", "to_world": [{"translate": [0.8, 2.5, 0.5]}, {"rotate": {"axis": [1, 0, 0],
                                                                                              "angle": 90}}],
                     "emitter": {"type": "area", "radiance": 6.0}}
    return load_scene_dict(d)


class ZeroRest:
    """A split cache whose every prediction of R is 0."""

    split_direct = True

    def query(self, records):
        return np.zeros((len(records), 3))


def _unstyled(scene):
    return StyleSet(scene, {}, [], None)


def test_split_render_with_a_zero_rest_is_the_direct_light():
    """max_depth 2 under a point light: I at the first hit is Le + the light-sampled direct light
    alone (a point light is never hit by a BSDF sample), so a split cache that predicts R = 0 must
    render what the path tree renders; a plain cache that predicts 0 renders black."""
    s = lit_scene(2, "point")
    ss, ex = _unstyled(s), ExactConfig()
    exact = PathTreeIntegrator(s, EmbreeTracer(s), ss, ex).render(64, 0).images()["rgb"]
    split = CachedIntegrator(s, EmbreeTracer(s), ss, ex, ZeroRest(), gather=0, direct_samples=4)
    img = split.render(64, 1).images()["rgb"]
    assert exact.mean() > 0.05
    # per pixel: same camera-sample noise on both sides (64 spp), a point light's D is exact
    np.testing.assert_allclose(img.mean(axis=(0, 1)), exact.mean(axis=(0, 1)), rtol=0.03)
    assert np.abs(img - exact).mean() < 0.08 * exact.mean()

    class Zero(ZeroRest):
        split_direct = False

    black = CachedIntegrator(s, EmbreeTracer(s), ss, ex, Zero(), gather=0).render(4, 1).images()["rgb"]
    assert black.max() == 0.0


def test_split_direct_samples_are_averaged_not_summed():
    """Under an area light, K = 1 and K = 16 light samples estimate the same D (the image means
    agree within their noise) and K = 16 is less noisy pixel by pixel."""
    s = lit_scene(2, "area")
    ss, ex = _unstyled(s), ExactConfig()
    imgs = {k: CachedIntegrator(s, EmbreeTracer(s), ss, ex, ZeroRest(), gather=0, direct_samples=k).render(4, 2)
            .images()["rgb"] for k in (1, 16)}
    ref = CachedIntegrator(s, EmbreeTracer(s), ss, ex, ZeroRest(), gather=0, direct_samples=64).render(64, 3) \
        .images()["rgb"]
    assert ref.mean() > 0.02
    np.testing.assert_allclose(imgs[16].mean(), imgs[1].mean(), rtol=0.05)
    err = {k: np.sqrt(((v - ref) ** 2).mean()) for k, v in imgs.items()}
    assert err[16] < 0.6 * err[1], err


@pytest.mark.parametrize("td_lambda", [0.0, 0.5])
def test_split_targets_are_the_full_targets_less_le_and_d(td_lambda):
    """On real training paths (area light, depth 4, a cel style on the ball so that g is not
    linear): when the split prediction is the full one less Le + D at every vertex, the split
    targets are exactly the full targets less Le_i + D_i."""
    s = lit_scene(4, "area")
    cel = {"c": make_style({"type": "cel", "thresholds": [0.3], "levels": [0.2, 0.9]}, "styles.c", "c")}
    ss = StyleSet(s, cel, [BindingSpec(style="c", shape="ball")], None)
    full = NRCSampler(s, EmbreeTracer(s), ss, ExactConfig())
    tp = full.training_paths(2048, 0, 0)
    assert (tp.style >= 0).any() and (tp.nxt >= 0).any() and np.abs(tp.direct).max() > 0
    rng = np.random.default_rng(0)
    own = tp.le + tp.direct
    pred_full = own + rng.uniform(0.05, 1.0, own.shape)
    split = NRCSampler(s, EmbreeTracer(s), ss, ExactConfig(), split_direct=True)
    T_full = full.targets(tp, pred_full, td_lambda)
    T_split = split.targets(tp, pred_full - own, td_lambda)
    np.testing.assert_allclose(T_split, T_full - own, rtol=1e-12, atol=1e-12)
    # and the style's sensitivity reads the same I
    np.testing.assert_allclose(split.sensitivity(tp, pred_full - own), full.sensitivity(tp, pred_full))


def test_split_gather_reads_le_plus_one_light_sample_at_the_next_vertex():
    """A gather (K one-bounce samples) with a split cache: each next vertex's I is Le + one light
    sample + R there. Under a point light at max_depth 3, R at the next vertex is 0 (nothing
    emits that a BSDF sample can hit), so a zero-rest cache renders the full two-bounce image;
    leaving out the next vertex's light sample would drop the one-bounce indirect light."""
    s = lit_scene(3, "point", wall=True)
    ss, ex = _unstyled(s), ExactConfig()
    exact = PathTreeIntegrator(s, EmbreeTracer(s), ss, ex).render(64, 0).images()["rgb"]
    s2 = lit_scene(2, "point", wall=True)
    direct_only = PathTreeIntegrator(s2, EmbreeTracer(s2), _unstyled(s2), ex).render(64, 0).images()["rgb"]
    img = CachedIntegrator(s, EmbreeTracer(s), ss, ex, ZeroRest(), gather=8).render(16, 1).images()["rgb"]
    bounce = exact.mean() - direct_only.mean()
    assert bounce > 0.05 * exact.mean(), "the scene has too little one-bounce light to test this"
    assert abs(img.mean() - exact.mean()) < 0.2 * bounce, (img.mean(), exact.mean(), direct_only.mean())


def test_split_cache_trains_renders_and_is_kept_on_resume(tmp_path, capsys):
    """train with cache.split_direct prints it in the plan, the checkpoint's cached render adds
    the light samples (its report says so), and resuming without the split is refused in one
    line naming it (the checkpoint's targets are of R, not of I)."""
    import json

    from training.cli import main

    tiny = ["--set", "training.paths_per_iter=256", "--set", "training.batch_size=256", "--set",
            "training.batches_per_iter=1", "--width", "8", "--height", "8", "--no-progress"]
    run = tmp_path / "run"
    assert main(["train", "configs/cel-cornell.yaml", "--set", "cache.split_direct=true", "--set",
                 "training.iterations=2", "--out", str(run)] + tiny) == 0
    assert "cache.split_direct = True: set in the config" in capsys.readouterr().err
    ck = str(run / "checkpoints" / "step-000000002.ckpt")
    out = tmp_path / "c.exr"
    assert main(["render", "configs/cel-cornell.yaml", "--mode", "cached", "--checkpoint", ck, "--spp", "2",
                 "--width", "8", "--height", "8", "--out", str(out), "--no-progress"]) == 0
    r = json.loads((tmp_path / "c.report.json").read_text())
    assert r["cached"]["split_direct"] is True and r["cached"]["direct_samples"] == 16
    assert r["counters"]["nan_caught"] == 0 and r["rays"]["shadow"] >= 16 * 64
    capsys.readouterr()
    assert main(["train", "configs/cel-cornell.yaml", "--set", "training.iterations=3", "--out", str(run),
                 "--resume"] + tiny) == 2
    err = capsys.readouterr().err
    assert "cache.split_direct True -> False" in err and len(err.strip().splitlines()) == 1
