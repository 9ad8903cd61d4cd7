"""Training targets through smooth vertices (``training.through_smooth``): where a path's next
vertex is glass or a mirror, the target follows the path through it instead of asking the cache
for a delta response (nlnrc_style.integrators.nrc.NRCSampler.targets)."""

from __future__ import annotations

import numpy as np
from test_cache_split import lit_scene

from nlnrc_style.integrators import NRCSampler
from nlnrc_style.integrators.nrc import ROUGH
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.styles.binding import StyleSet
from nlnrc_style.tracing import EmbreeTracer


def _paths(scene, n=4096):
    ss = StyleSet(scene, {}, [], None)
    sampler = NRCSampler(scene, EmbreeTracer(scene), ss, ExactConfig())
    tp = sampler.training_paths(n, 0, 0)
    pred = np.random.default_rng(1).uniform(0.05, 1.0, (len(tp.records), 3))
    return sampler, tp, pred


def test_a_target_before_glass_takes_the_glass_vertex_own_target():
    """Unstyled paths through a glass sphere, a random stand-in for the cache: a row whose next
    vertex is rough keeps the bootstrapped target exactly; a row whose next vertex j is glass
    differs from it by beta_next (T_j - cache_j): T_j itself in place of the cache's guess there,
    with T_j built the same way (chains of several glass vertices included)."""
    s = lit_scene(6, "area", glass=True)
    sampler, tp, pred = _paths(s)
    T0 = sampler.targets(tp, pred)
    Ts = sampler.targets(tp, pred, through_smooth=True)
    smooth = tp.records.roughness <= ROUGH
    has = tp.nxt >= 0
    j = tp.nxt
    via_glass = has & smooth[np.maximum(j, 0)]
    via_rough = has & ~smooth[np.maximum(j, 0)]
    assert via_glass.sum() > 100 and via_rough.sum() > 100
    assert (via_glass & smooth).sum() > 10  # glass to glass (inside the sphere)
    np.testing.assert_array_equal(Ts[via_rough], T0[via_rough])
    np.testing.assert_array_equal(Ts[~has], T0[~has])
    g = via_glass
    want = T0[g] + tp.beta_next[g] * (Ts[j[g]] - pred[j[g]])
    np.testing.assert_allclose(Ts[g], want, rtol=1e-12, atol=1e-12)
    # and the two differ where it matters (the stand-in cache is no glass)
    assert np.abs(Ts[g] - T0[g]).max() > 1e-3


def test_through_smooth_changes_nothing_without_smooth_surfaces():
    """A scene of diffuse surfaces only: the targets are bit-identical with and without it, at
    lambda 0 and 0.5."""
    s = lit_scene(4, "area")
    sampler, tp, pred = _paths(s, 2048)
    assert not np.any(tp.records.roughness <= ROUGH)
    for lam in (0.0, 0.5):
        np.testing.assert_array_equal(sampler.targets(tp, pred, lam, through_smooth=True),
                                      sampler.targets(tp, pred, lam))


def test_smooth_vertices_are_not_drawn_unless_the_render_queries_them():
    """cel-glass-compare (gather 0: the cached render queries rough vertices only): with the
    default through_smooth the glass ball's training vertices are never drawn into a batch,
    every other vertex may be, and the plan names the glass; off, the glass is drawn again."""
    from test_cache_focus import session

    from training.trainer import Trainer

    s = session("cel-glass-compare", **{"training.paths_per_iter": 2048})
    tr = Trainer(s, "/nonexistent-not-written")
    tp = tr.sampler.training_paths(2048, 0, 0)
    zero = np.zeros((len(tp.style), 3))
    smooth = tp.records.roughness <= ROUGH
    assert smooth.sum() > 50 and np.all(tp.style[smooth] < 0)  # the glass is unstyled here
    w = tr.draw_weights(tp, zero)
    assert np.all(w[smooth] == 0.0) and np.all(w[~smooth] > 0.0)
    plan = {item.key: item for item in s.plan}
    assert plan["training.through_smooth"].value is True and "glass" in plan["training.through_smooth"].reason
    off = Trainer(session("cel-glass-compare", **{"training.through_smooth": False}), "/nonexistent")
    assert np.all(off.draw_weights(tp, zero)[smooth] > 0.0)


def test_a_styled_smooth_vertex_is_still_trained():
    """With cel bound to the glass ball itself, the ball's vertices stay in the draws: their
    parents' targets read g(cache) there (one sample inside g would be biased)."""
    from test_cache_focus import session

    from training.trainer import Trainer

    s = session("cel-glass-compare", **{"training.paths_per_iter": 2048, "bindings[0].bsdf": "glass-sphere.bsdf"})
    tr = Trainer(s, "/nonexistent-not-written")
    tp = tr.sampler.training_paths(2048, 0, 0)
    smooth = tp.records.roughness <= ROUGH
    styled = smooth & (tp.style >= 0)
    assert styled.sum() > 50
    w = tr.draw_weights(tp, np.zeros((len(tp.style), 3)))
    assert np.all(w[styled] > 0.0) and np.all(w[smooth & ~styled] == 0.0)
