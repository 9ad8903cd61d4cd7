"""Closed-form nonlinear tests: an emissive closed box with a style at every vertex.

The box is a cube with inward normals, diffuse reflectance rho and an area emitter of radiance Le
on every face; the camera is inside. Every vertex at depth k sees the same radiance, so the SRE
(emission inside g, L of the next vertex inside the integral) is a short recursion over depths:

    L_{M-1} = g_{M-1}(Le)                 (max_depth M segments: the last vertex has no bounce)
    L_k     = g_k(Le + rho L_{k+1})       (k < M - 1; the integral of f L cos is rho L_{k+1})

with g_k(x) = s g(x / s) for k > 0 (``indirect_scale`` s) and the pixel value L_0. Light
sampling is a control variate (path_tree.py), so ``stylize_emitters`` changes the variance and
not this value. The exact side (each estimator) and the cached side (after training) must land
within their noise of it; these tests do not compare against the base tracer, so a bug the
renderers share cannot pass them.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from conftest import camera

from nlnrc_style.integrators import CachedIntegrator, PathTreeIntegrator
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.styles import make_style
from nlnrc_style.styles.binding import BindingSpec, StyleSet
from nlnrc_style.tracing import EmbreeTracer

RHO, LE, GAMMA = 0.6, 0.3, 2.2


def box_dict(max_depth=3, w=2, h=2):
    return {"type": "scene", "sensor": camera([0.1, 0.05, 0.0], [0.3, 0.2, -1], fov=60, w=w, h=h, spp=1),
            "box": {"type": "cube", "flip_normals": True,
                    "bsdf": {"type": "diffuse", "id": "boxmat", "reflectance": RHO},
                    "emitter": {"type": "area", "radiance": LE}},
            "integrator": {"type": "path", "max_depth": max_depth, "rr_depth": 100}}


def analytic(g_at, max_depth: int) -> float:
    """L_0 of the recursion above; ``g_at(k)`` is the scalar map applied at depth k."""
    L = g_at(max_depth - 1)(LE)
    for k in range(max_depth - 2, -1, -1):
        L = g_at(k)(LE + RHO * L)
    return float(L)


def gamma_style(scale=1.0):
    return {"type": "gamma", "gamma": GAMMA, "indirect_scale": scale}


def gamma_at(scale=1.0):
    """g_k by hand: x^(1/gamma) with the indirect normalisation s g(x / s) at k > 0."""
    def g_at(k):
        s = scale if k > 0 else 1.0
        return lambda x: s * (x / s) ** (1.0 / GAMMA)
    return g_at


def chebyshev_at(scale, degree, lo, hi, max_depth):
    """What the Chebyshev estimator is unbiased for: the degree-m interpolant of g_k on [lo, hi]
    at the branching depths (numpy's own fit), g_k itself at the last vertex (one evaluation)."""
    g = gamma_at(scale)
    fits = {k: np.polynomial.Chebyshev.interpolate(g(k), degree, domain=[lo, hi]) for k in range(max_depth - 1)}
    return lambda k: fits[k] if k in fits else g(k)


def exact_integrator(estimator, stylize, inner, scale=1.0, max_depth=3, w=2, h=2, **est_cfg):
    s = load_scene_dict(box_dict(max_depth, w, h))
    st = {"g": make_style(gamma_style(scale), "styles.g", "g")}
    ss = StyleSet(s, st, [BindingSpec("g", shape="box")], None, stylize_emitters=stylize)
    ex = ExactConfig(inner_samples=list(inner), estimator=estimator, stylize_emitters=stylize, **est_cfg)
    return PathTreeIntegrator(s, EmbreeTracer(s), ss, ex), st["g"]


def mean_and_error(img):
    """Mean over pixels and its standard error (pixels are independent estimates of L_0)."""
    v = img.mean(axis=2).ravel()
    return float(v.mean()), float(v.std(ddof=1) / np.sqrt(len(v)))


def test_the_recursion_reproduces_linear_transport_and_truncation():
    ident = lambda k: (lambda x: x)  # noqa: E731
    assert analytic(ident, 1) == pytest.approx(LE)  # max_depth 1: emission only
    assert analytic(ident, 3) == pytest.approx(LE * (1 + RHO + RHO**2))


# (estimator, inner samples, spp, pixels): direct needs enough N for its mollification bias
# (~ g'' var / 2N) to stay below the noise; the unbiased estimators need only what their noise asks.
CASES = [("direct", [64, 16], 4, 2), ("chebyshev", [16, 16], 4, 2), ("power_series", [1], 8, 8)]


@pytest.mark.parametrize("stylize", [True, False], ids=["stylize_emitters", "plain_emitters"])
@pytest.mark.parametrize("estimator, inner, spp, w", CASES, ids=[c[0] for c in CASES])
def test_exact_matches_the_closed_form(estimator, inner, spp, w, stylize):
    # indirect_scale 2 for the unbiased estimators: they must fit the depth-scaled map.
    scale = 1.0 if estimator == "direct" else 2.0
    est_cfg = {"chebyshev": {"degree": 8, "lo": 0.0, "hi": 2.0}} if estimator == "chebyshev" else {}
    it, _ = exact_integrator(estimator, stylize, inner, scale, w=w, h=w, **est_cfg)
    img = it.render(spp, 0).images()["rgb"]
    m, se = mean_and_error(img)
    g_at = chebyshev_at(scale, 8, 0.0, 2.0, 3) if estimator == "chebyshev" else gamma_at(scale)
    ref = analytic(g_at, 3)
    assert abs(m - ref) < 4.0 * se + 2e-3, (m, se, ref)
    if scale != 1.0:  # the depth-scaled answer differs from the unscaled one by far more than the noise
        assert abs(analytic(gamma_at(1.0), 3) - ref) > 20 * se


def test_stylize_emitters_changes_the_variance_not_the_image():
    """Direct, large N: both settings estimate the same L_0 (the bug: 0.859 against 0.8996)."""
    a, _ = exact_integrator("direct", True, [32, 8])
    b, _ = exact_integrator("direct", False, [32, 8])
    ma, sa = mean_and_error(a.render(4, 1).images()["rgb"])
    mb, sb = mean_and_error(b.render(4, 1).images()["rgb"])
    assert abs(ma - mb) < 4 * np.hypot(sa, sb) + 3e-3, (ma, mb)


def _cached_session(tmp_path, stylize, iterations, max_depth=3):
    from training.session import open_session

    d = {"scene": box_dict(max_depth, 4, 4), "styles": {"g": gamma_style()},
         "bindings": [{"shape": "box", "style": "g"}],
         "exact": {"stylize_emitters": stylize, "inner_samples": [1]},
         "cache": {"network": {"otype": "FullyFusedMLP", "n_neurons": 32, "n_hidden_layers": 2}},
         "training": {"iterations": iterations, "paths_per_iter": 2048, "batch_size": 2048, "batches_per_iter": 4},
         "cached": {"gather": 0}}
    path = tmp_path / f"box-{int(stylize)}.yaml"
    path.write_text(yaml.safe_dump(d))
    return open_session(str(path))


@pytest.mark.parametrize("stylize", [True, False], ids=["stylize_emitters", "plain_emitters"])
def test_cached_matches_the_closed_form_after_training(tmp_path, stylize):
    """Trained cache, no final gather: the render is g(cache(v_0)) at every pixel, so its error is
    the cache's, and the cache's fixed point is I_0 = Le + rho L_1 only if the targets are right."""
    from training.trainer import Trainer

    s = _cached_session(tmp_path, stylize, 60)
    tr = Trainer(s, str(tmp_path / f"run{int(stylize)}"))
    tr.run(progress=False)
    ci = CachedIntegrator(s.scene, s.tracer, s.styleset, s.cfg.exact, tr.cache, 0)
    img = ci.render(2, 0).images()["rgb"]
    ref = analytic(gamma_at(), 3)
    # The cache's error, not noise, dominates: 1 % of L_0 (the emitter bug was 4.5 %).
    assert abs(img.mean() - ref) < 0.01 * ref, (img.mean(), ref)
    # The cache learned each depth's I_k (depth one-hot): I_1 = Le + rho g(Le), I_2 = Le.
    tp = tr.sampler.training_paths(2048, 5, 10**6)
    pred = tr.cache.query(tp.records).mean(axis=1)
    g = gamma_at()(0)
    for k, want in ((0, LE + RHO * g(LE + RHO * g(LE))), (1, LE + RHO * g(LE)), (2, LE)):
        got = pred[tp.records.depth == k].mean()
        assert abs(got - want) < 0.015 * want, (k, got, want)


class StubCache:
    """A radiance cache that predicts the same I for every vertex."""

    def __init__(self, value):
        self.value = value
        self.queried = 0

    def query(self, records):
        self.queried += len(records)
        return np.full((len(records), 3), self.value)


def _styleset(scene, stylize, bindings, styles=None):
    styles = styles or {"g": make_style(gamma_style(), "styles.g", "g")}
    return StyleSet(scene, styles, [BindingSpec(**b) for b in bindings], None, stylize_emitters=stylize)


@pytest.mark.parametrize("stylize", [True, False], ids=["stylize_emitters", "plain_emitters"])
def test_cached_control_variate_with_a_stub_cache(stylize):
    """Closed box, camera vertex unstyled (skip_first_hit), every deeper vertex gamma-styled, a cache
    that answers C. The gather at the camera vertex averages D + beta (g(C) - w_light c(Le)) over
    K samples (c = g with stylize_emitters, else identity); light sampling D and the subtracted term
    cancel in expectation, so the pixel is Le (seen directly) + rho g(C), whatever c is."""
    s = load_scene_dict(box_dict(3, 8, 8))
    ss = _styleset(s, stylize, [{"style": "g", "shape": "box", "skip_first_hit": True}])
    C = 0.5
    cache = StubCache(C)
    ci = CachedIntegrator(s, EmbreeTracer(s), ss, ExactConfig(stylize_emitters=stylize), cache, 8)
    m, se = mean_and_error(ci.render(4, 0).images()["rgb"])
    ref = LE + RHO * C ** (1 / GAMMA)
    assert cache.queried > 0
    assert abs(m - ref) < 4 * se + 1e-3, (m, se, ref)


def _glass_plane(w=12, h=12):
    """Camera -> smooth glass rectangle -> constant sky of radiance 1 (both ways)."""
    return load_scene_dict({
        "type": "scene", "sensor": camera([0, 0, 0], [0, 0, -1], fov=30, w=w, h=h, spp=1),
        "pane": {"type": "rectangle", "to_world": [{"translate": [0, 0, -1]}, {"rotate": {"axis": [1, 0, 0],
                 "angle": 35}}, {"scale": 2}], "bsdf": {"type": "dielectric", "id": "glass"}},
        "sky": {"type": "constant", "radiance": 1.0},
        "integrator": {"type": "path", "max_depth": 4}})


def test_cached_and_exact_agree_at_a_styled_glass_vertex():
    """At the glass the inner samples are 1 (reflected sky, probability F) or the refracted sky's
    value: cel with a threshold between them. g of one sample (the old cached rule) is far from
    g of the mean of N_d samples, which the path tree computes; the cached render now runs the same
    estimator over N_d continuations, so both estimate the same thing."""
    s = _glass_plane()
    cel = {"c": make_style({"type": "cel", "thresholds": [0.7], "levels": [0.2, 0.9]}, "styles.c", "c")}
    ss = _styleset(s, True, [{"style": "c", "bsdf": "glass", "then": "disable"}], cel)
    ex = ExactConfig(inner_samples=[4])
    exact = PathTreeIntegrator(s, EmbreeTracer(s), ss, ex).render(16, 0).images()["rgb"]
    cached = CachedIntegrator(s, EmbreeTracer(s), ss, ex, StubCache(0.0), 4).render(16, 1).images()["rgb"]
    me, se = mean_and_error(exact)
    mc, sc = mean_and_error(cached)
    assert abs(me - mc) < 4 * np.hypot(se, sc) + 2e-3, (me, mc, se, sc)
    one = CachedIntegrator(s, EmbreeTracer(s), ss, ExactConfig(inner_samples=[1]), StubCache(0.0), 4)
    m1, s1 = mean_and_error(one.render(16, 1).images()["rgb"])
    assert abs(m1 - me) > 6 * np.hypot(se, s1), "the test scene does not separate g(X) from g(mean X)"


def test_unbounded_max_depth_is_the_same_bound_for_training_and_cached_renders():
    """max_depth -1: the path tree is unbounded (Russian roulette); training paths and cached
    renders were cut at 16 bounces. In a closed box with rho = 0.9 paths reach past 16."""
    from nlnrc_style.integrators import NRCSampler
    from nlnrc_style.integrators.path_tree import UNBOUNDED_DEPTH, depth_bound

    d = box_dict(-1, 2, 2)
    d["box"]["bsdf"]["reflectance"] = 0.9
    d["integrator"]["rr_depth"] = 5
    s = load_scene_dict(d)
    assert depth_bound(s.integrator) == UNBOUNDED_DEPTH
    ss = _styleset(s, True, [{"style": "g", "shape": "box"}])
    tp = NRCSampler(s, EmbreeTracer(s), ss, ExactConfig()).training_paths(4096, 0, 0)
    depth = tp.records.depth
    assert depth.max() > 20
    # Roulette ends paths without bias: survivors carry beta / q, the killed vertex has no successor.
    assert np.all(tp.beta_next[(tp.nxt >= 0) & (depth >= 5)].max(axis=1) >= 0.9)
    assert np.all(tp.nxt[depth == depth.max()] == -1)
