"""Where the cache's training effort goes and where the cached render queries it: the vertices a
cached render queries, the styles' sensitivity, weighted batch draws, the glossy gather."""

import numpy as np
import pytest

from nlnrc_style.integrators import NRCSampler
from nlnrc_style.integrators.nrc import ROUGH, glossy_materials
from nlnrc_style.render import RenderOptions
from training.cached import cached_integrator
from training.session import open_session
from training.trainer import Trainer


def session(name, w=16, h=16, **over):
    return open_session(f"configs/{name}.yaml", RenderOptions(width=w, height=h, overrides=over))


def sampler(s):
    return NRCSampler(s.scene, s.tracer, s.styleset, s.cfg.exact)


def parents(tp):
    par = np.full(len(tp.nxt), -1, np.int64)
    has = tp.nxt >= 0
    par[tp.nxt[has]] = np.nonzero(has)[0]
    return par


def test_query_vertices_are_the_first_rough_vertex_of_each_path():
    s = session("hatching-glass-compare")
    tp = sampler(s).training_paths(4096, 0, 0)
    q = sampler(s).query_vertices(tp)
    rec, par = tp.records, parents(tp)
    rough = rec.roughness > ROUGH
    # Brute force: a vertex is queried iff it is rough and every vertex before it on its path is smooth.
    want = np.zeros(len(rec), bool)
    for i in range(len(rec)):
        j, ok = par[i], True
        while j >= 0:
            ok &= not rough[j]
            j = par[j]
        want[i] = ok and rough[i]
    assert np.array_equal(q, want)
    # Through the glass sphere some first rough vertices lie deeper than the camera's first hit.
    assert q[rec.depth == 0].sum() > 0 and q[rec.depth > 0].sum() > 0
    assert not q[(rec.depth == 0) & ~rough].any()
    # With a gather everywhere the queried vertices are the ones after them.
    qg = sampler(s).query_vertices(tp, gather=4)
    assert np.array_equal(qg, np.isin(np.arange(len(rec)), tp.nxt[want & (tp.nxt >= 0)]))


def test_glossy_gather_queries_one_bounce_after_glossy_vertices():
    s = session("toon-metal-compare")
    gl = glossy_materials(s.scene)
    names = s.scene.materials.names
    assert gl[names.index("metal")] and gl[names.index("plastic")] and not gl[names.index("white")]
    tp = sampler(s).training_paths(4096, 0, 0)
    rec = tp.records
    first = sampler(s).query_vertices(tp)
    q = sampler(s).query_vertices(tp, gather=0, gather_glossy=8)
    glossy_first = first & gl[rec.material]
    assert glossy_first.sum() > 20
    assert not q[glossy_first].any() and np.array_equal(q[first & ~gl[rec.material]], np.ones((first & ~gl[
        rec.material]).sum(), bool))
    after = tp.nxt[glossy_first & (tp.nxt >= 0)]
    assert q[after].all() and q.sum() == (first & ~gl[rec.material]).sum() + len(after)


def test_sensitivity_is_zero_inside_a_band_and_large_at_its_edges():
    s = session("cel-compare")  # cel thresholds 0.15 and 0.5 of the mean of RGB
    smp = sampler(s)
    tp = smp.training_paths(2048, 0, 0)
    styled = tp.style >= 0
    assert styled.sum() > 100
    n = len(tp.style)
    # Grey predictions: mean of RGB = the value.
    for v, inside in ((0.3, True), (0.5, False), (0.9, True), (0.151, False)):
        sens = smp.sensitivity(tp, np.full((n, 3), v))
        if inside:
            assert np.all(sens[styled] < 1e-9)
        else:
            assert np.all(sens[styled] > 1.0)
        # Unstyled vertices: the identity, whose relative change is that of I.
        assert np.allclose(sens[~styled], v / (v + 0.01))


def test_weighted_draws_follow_the_boosts():
    s = session("toon-metal-compare", **{"training.query_boost": 5.0, "training.paths_per_iter": 2048})
    tr = Trainer(s, "/nonexistent-not-written")
    tp = tr.sampler.training_paths(2048, 0, 0)
    w = tr.draw_weights(tp, np.zeros((len(tp.style), 3)))
    q = tr.sampler.query_vertices(tp, s.side.cached.gather, s.side.cached.gather_glossy)
    assert np.all(w[q] == 5.0) and np.all(w[~q] == 1.0)
    zero = np.zeros((len(tp.style), 3))
    assert Trainer(session("toon-metal-compare", **{"training.query_boost": 1.0}), "/nonexistent").draw_weights(
        tp, zero) is None  # no boost: uniform draws
    # auto (the default): the query vertices get half of the draws.
    assert 0.1 < q.mean() < 0.45
    wa = Trainer(session("toon-metal-compare"), "/nonexistent").draw_weights(tp, zero)
    assert wa[q].sum() / wa.sum() == pytest.approx(0.5) and np.all(wa[~q] == 1.0)


class FakeCache:
    """A deterministic 'cache': I = 0.3 albedo + 0.2 position (clipped)."""

    def query(self, rec):
        return np.clip(0.3 * rec.albedo + 0.2 * rec.p, 0.0, None)


def test_glossy_gather_equals_the_full_gather_on_glossy_pixels_and_the_cache_elsewhere():
    s = session("toon-metal-compare", 24, 24)
    imgs = {}
    for name, g, gg in (("none", 0, 0), ("glossy", 0, 4), ("all", 4, 0)):
        s.side.cached.gather, s.side.cached.gather_glossy = g, gg
        imgs[name] = cached_integrator(s, FakeCache()).render(2, 3).images()
    sid = imgs["none"]["shape_id"]
    names = [sh.name for sh in s.scene.shapes]
    # Pixels inside one shape (their 4 neighbours' sample 0 hit it too), so all samples hit it.
    inner = np.ones_like(sid, bool)
    for ax in (0, 1):
        for sh in (1, -1):
            inner &= np.roll(sid, sh, axis=ax) == sid
    glossy_px = np.isin(sid, [names.index("metal-sphere"), names.index("plastic-sphere")]) & inner
    diffuse_px = ~np.isin(sid, [names.index("metal-sphere"), names.index("plastic-sphere")]) & inner & (sid >= 0)
    assert glossy_px.sum() > 20 and diffuse_px.sum() > 200
    for ch in ("rgb", "inner_I_r", "inner_I_g", "inner_I_b"):
        a, b, c = (imgs[k][ch] for k in ("glossy", "all", "none"))
        assert np.array_equal(a[glossy_px], b[glossy_px])  # the same gather, the same random streams
        assert np.array_equal(a[diffuse_px], c[diffuse_px])  # the cache at the vertex itself
    assert not np.allclose(imgs["glossy"]["rgb"][glossy_px], imgs["none"]["rgb"][glossy_px])


@pytest.mark.parametrize("bad", [{"training.query_boost": 0.5}, {"training.sensitivity_boost": -1.0},
                                 {"cached.gather_glossy": -2}])
def test_bad_focus_settings_fail_in_one_line(bad, capsys):
    from training.cli import main

    key = next(iter(bad))
    assert main(["train", "configs/toon-metal-compare.yaml", "--set", f"{key}={bad[key]}", "--no-progress"]) == 2
    err = capsys.readouterr().err.strip()
    assert key in err and len(err.splitlines()) == 1
