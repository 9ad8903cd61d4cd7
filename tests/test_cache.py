"""The neural radiance cache: encodings, loss, EMA, checkpoints, feature specs, training, cached renders."""

import copy
import os

import numpy as np
import pytest
import torch
from conftest import camera

from cache.encodings import Composite, Frequency, HashGrid, Identity, OneBlob, TriangleWave, make_encoding
from cache.features import FeatureSpec
from cache.model import NeuralRadianceCache, bf16_supported, load_checkpoint, save_checkpoint
from cache.network import EMA, l2, relative_l2, relative_l2_luminance
from nlnrc_style.errors import ConfigError
from nlnrc_style.integrators import CachedIntegrator
from nlnrc_style.render import RenderOptions
from training.session import open_session
from training.trainer import Trainer

CONFIGS = sorted(f[:-5] for f in os.listdir("configs") if f.endswith(".yaml"))


def test_encoding_widths_and_values():
    x = torch.tensor([[0.0, 0.25, 0.5], [0.125, 0.75, 1.0]])
    assert Identity(3)(x).equal(x)
    f = Frequency(3, 4)
    y = f(x)
    assert f.n_output_dims == y.shape[1] == 24
    assert torch.allclose(y[1, :4], torch.sin(torch.tensor([1.0, 2, 4, 8]) * torch.pi * 0.125))
    t = TriangleWave(3, 5)
    yt = t(x)
    assert yt.shape[1] == t.n_output_dims == 15 and yt.min() >= -1 and yt.max() <= 1
    assert torch.allclose(yt[0, 5:10], torch.tensor([0.0, 1.0, -1.0, -1.0, -1.0]))  # x = 0.25
    ob = OneBlob(3, 8)
    yo = ob(torch.tensor([[0.5, 0.3, 0.7]]))
    assert yo.shape[1] == 24 and torch.allclose(yo.view(3, 8).sum(1), torch.ones(3), atol=1e-6)
    assert torch.argmax(yo.view(3, 8)[1]) == 2  # 0.3 falls in bin [0.25, 0.375)
    xs = torch.cat([torch.rand(500, 3), torch.tensor([[0.0, 1.0, 0.5], [1 / 8, 7 / 8, 0.9999]])])
    assert torch.allclose(ob(xs), ob.forward_torch(xs), atol=1e-6)  # compiled == torch reference


def test_hash_grid_interpolates_and_trains():
    torch.manual_seed(0)
    hg = HashGrid(3, n_levels=4, n_features_per_level=2, log2_hashmap_size=10, base_resolution=4)
    x = torch.rand(64, 3)
    y = hg(x)
    assert y.shape == (64, 8) and hg.n_output_dims == 8
    # Continuity: a tiny move changes the output a little.
    assert torch.allclose(hg(x + 1e-6), y, atol=1e-6)
    y.sum().backward()
    assert hg.tables.grad is not None and hg.tables.grad.abs().sum() > 0
    # At a lattice point of the dense level 0 (resolution 4) the output is that vertex's entry.
    with torch.no_grad():
        hg.tables.uniform_(-1, 1)
        v = hg(torch.tensor([[1 / 4, 2 / 4, 3 / 4]]))[0, :2]
        assert torch.allclose(v, hg.tables[0, 1 + 5 * (2 + 5 * 3)], atol=1e-6)
        # Midway between two lattice points along x: the mean of their entries.
        m = hg(torch.tensor([[1.5 / 4, 2 / 4, 3 / 4]]))[0, :2]
        assert torch.allclose(m, 0.5 * (hg.tables[0, 1 + 5 * 17] + hg.tables[0, 2 + 5 * 17]), atol=1e-6)


def test_compiled_hash_grid_matches_the_torch_reference():
    torch.manual_seed(1)
    # 3 dense levels and 3 hashed ones (per_level_scale 2: 4, 8, 16 dense in 2^12; 32.. hashed).
    hg = HashGrid(3, n_levels=6, n_features_per_level=2, log2_hashmap_size=12, base_resolution=4)
    assert 0 < hg.n_dense < hg.n_levels
    with torch.no_grad():
        hg.tables.uniform_(-1, 1)
    x = torch.rand(2000, 3)
    x[:3] = torch.tensor([[0.0, 0.0, 0.0], [1.0, 1.0, 1.0], [0.5, 0.25, 0.999999]])
    y, ref = hg(x), hg.forward_torch(x)
    assert torch.allclose(y, ref, atol=1e-6)
    g = torch.randn_like(y)
    (y * g).sum().backward()
    grad = hg.tables.grad.clone()
    hg.tables.grad = None
    (ref * g).sum().backward()
    assert torch.allclose(grad, hg.tables.grad, atol=1e-4) and grad.abs().sum() > 0


def test_composite_splits_inputs_and_checks_widths():
    c = make_encoding({"otype": "Composite", "nested": [
        {"otype": "Identity", "n_dims_to_encode": 2}, {"otype": "OneBlob", "n_bins": 4, "n_dims_to_encode": 1}]}, 3)
    assert isinstance(c, Composite) and c.n_output_dims == 6
    assert c(torch.tensor([[0.1, 0.2, 0.3]]))[0, :2].allclose(torch.tensor([0.1, 0.2]))
    with pytest.raises(ConfigError, match="cover 3 dims but the cache has 4"):
        make_encoding({"otype": "Composite", "nested": [{"otype": "Identity", "n_dims_to_encode": 3}]}, 4)
    with pytest.raises(ConfigError, match="unknown encoding otype 'Fourier'"):
        make_encoding({"otype": "Fourier"}, 3)


def test_precomputed_static_encodings_give_the_same_outputs_and_gradients():
    torch.manual_seed(0)
    c = make_encoding({"otype": "Composite", "nested": [
        {"otype": "OneBlob", "n_bins": 4, "n_dims_to_encode": 2},
        {"otype": "HashGrid", "n_levels": 2, "log2_hashmap_size": 8, "base_resolution": 4, "n_dims_to_encode": 3},
        {"otype": "Identity", "n_dims_to_encode": 1}]}, 6)
    assert c.is_static == [True, False, True]
    with torch.no_grad():
        c.mods[1].tables.uniform_(-1, 1)
    x = torch.rand(50, 6)
    st = c.encode_static(x)
    assert st.shape == (50, 8 + 1)
    a, b = c(x), c(x, st)
    assert torch.equal(a, b)
    a.square().sum().backward()
    ga = c.mods[1].tables.grad.clone()
    c.mods[1].tables.grad = None
    b2 = c(x, st)
    b2.square().sum().backward()
    assert torch.equal(ga, c.mods[1].tables.grad)


@pytest.mark.parametrize("loss", [relative_l2, relative_l2_luminance])
def test_relative_loss_treats_the_denominator_as_constant(loss):
    p = torch.tensor([[0.5, 1.0, 2.0]], requires_grad=True)
    y = torch.tensor([[1.0, 1.0, 1.0]])
    loss(p, y).backward()
    if loss is relative_l2:
        den = p.detach() ** 2 + 0.01
    else:
        den = (p.detach() @ torch.tensor([0.299, 0.587, 0.114]))[:, None] ** 2 + 0.01
    expected = 2 * (p.detach() - y) / den / p.numel()
    assert torch.allclose(p.grad, expected)


def test_l2_loss_weighs_every_vertex_alike():
    """Its gradient is 2 (p - y) / n whatever the brightness: a dark and a bright vertex equally
    far off pull alike (the relative losses pull the dark one 1 / p^2 times harder)."""
    p = torch.tensor([[0.1, 0.1, 0.1], [10.0, 10.0, 10.0]], requires_grad=True)
    y = p.detach() - 0.05
    l2(p, y).backward()
    assert torch.allclose(p.grad, torch.full_like(p, 2 * 0.05 / p.numel()))


def test_ema_is_bias_corrected_and_follows_the_weights():
    m = torch.nn.Linear(2, 1, bias=False)
    with torch.no_grad():
        m.weight.fill_(2.0)
    ema = EMA(m, 0.9)
    ema.update(m)
    out = torch.nn.Linear(2, 1, bias=False)
    ema.copy_to(out)
    assert torch.allclose(out.weight, torch.full((1, 2), 2.0))  # one update: exactly the weights
    with torch.no_grad():
        m.weight.fill_(4.0)
    ema.update(m)
    ema.copy_to(out)
    # (0.9 * 0.1 * 2 + 0.1 * 4) / (1 - 0.81)
    assert torch.allclose(out.weight, torch.full((1, 2), (0.18 + 0.4) / 0.19))


def session(name, **over):
    return open_session(f"configs/{name}.yaml", RenderOptions(width=8, height=8, overrides=over))


def test_feature_spec_models_only_what_the_scene_needs():
    assert session("cel-cornell").styleset is not None
    s = session("cel-cornell")
    spec = FeatureSpec.for_scene(s.scene, s.styleset)
    # All diffuse (Lambertian) materials of one roughness: no wo, no roughness.
    assert spec.names() == ["position", "normal", "albedo", "depth"] and spec.width == 17
    g = session("toon-metal-compare")  # gold and plastic: I depends on the view; roughness 0.2 and 1
    assert FeatureSpec.for_scene(g.scene, g.styleset).names()[:5] == ["position", "normal", "wo", "roughness",
                                                                       "albedo"]
    h = session("halftone")  # bindings write path state: flags one-hot (disabled, normal, 1 style)
    sh = FeatureSpec.for_scene(h.scene, h.styleset)
    assert sh.names()[-1] == "flags" and sh.width == 17 + 3
    e = session("environment")  # bare scene, max_depth 8, no styles
    assert FeatureSpec.for_scene(e.scene, e.styleset).width == 21


def test_checkpoint_round_trip_and_mismatch(tmp_path):
    s = session("cel-cornell", **{"training.paths_per_iter": 256, "training.batch_size": 256})
    tr = Trainer(s, str(tmp_path))
    tr.iterate()
    path = tr.save()
    x = torch.rand(32, tr.cache.spec.width)
    cache, _ = load_checkpoint(path, tr.cache.spec, s.scene_hash)
    assert torch.equal(cache.predict(x), tr.cache.predict(x)) and cache.step == tr.cache.step
    assert cache.factorize and tr.cache.factorize
    with pytest.raises(ConfigError, match="trained on another scene or styles"):
        load_checkpoint(path, tr.cache.spec, "0" * 16)
    other = copy.deepcopy(tr.cache.spec)
    other.fields = other.fields[:-1]
    with pytest.raises(ConfigError, match="cache inputs .* differ"):
        load_checkpoint(path, other, s.scene_hash)
    (tmp_path / "junk.ckpt").write_bytes(b"not a checkpoint")
    with pytest.raises(ConfigError, match="cannot read checkpoint"):
        load_checkpoint(str(tmp_path / "junk.ckpt"))


def test_factorized_prediction_is_emission_plus_albedo_times_network(tmp_path):
    s = session("cel-cornell", **{"training.paths_per_iter": 512})
    tr = Trainer(s, str(tmp_path))
    rec = tr.sampler.training_paths(512, 0, 0).records
    assert rec.emission is not None and np.any(rec.emission.max(axis=1) > 1.0)  # some paths saw the light
    x = tr.cache.features(rec)
    net = tr.cache.predict(x).numpy()
    q = tr.cache.query(rec)
    expect = rec.emission + np.maximum(rec.albedo, 0.05) * net
    assert np.allclose(q, expect, rtol=1e-5, atol=1e-6)
    # A network that outputs 0 predicts exactly the emission: the light's own radiance is not learned.
    with torch.no_grad():
        for prm in tr.cache.ema_model.parameters():
            prm.zero_()
    tr.cache._ema_dirty = False
    assert np.array_equal(tr.cache.query(rec), rec.emission.astype(np.float32).astype(np.float64))
    plain = NeuralRadianceCache(tr.cache.spec, factorize=False)
    assert np.allclose(plain.query(rec), plain.predict(x).numpy())


@pytest.mark.parametrize("name", CONFIGS)
def test_every_config_trains_for_two_steps(name, tmp_path):
    s = session(name, **{"training.paths_per_iter": 128, "training.batch_size": 128, "training.batches_per_iter": 1})
    tr = Trainer(s, str(tmp_path))
    tr.run(2, progress=False)
    assert tr.cache.step == 2 and np.isfinite(tr.history[-1]["loss"])


def test_same_seed_same_training(tmp_path):
    def train():
        s = session("cel-cornell", **{"training.paths_per_iter": 512, "training.batch_size": 256})
        tr = Trainer(s, str(tmp_path))
        tr.run(3, progress=False)
        return [r["loss"] for r in tr.history], tr.cache.predict(torch.full((4, tr.cache.spec.width), 0.5))

    (l1, p1), (l2, p2) = train(), train()
    assert l1 == l2 and torch.equal(p1, p2)


def test_resume_continues_from_the_last_checkpoint(tmp_path):
    over = {"training.paths_per_iter": 256, "training.batch_size": 256, "training.checkpoint_every": 2}
    a = Trainer(session("cel-cornell", **over), str(tmp_path / "a"))
    a.run(4, progress=False)
    b = Trainer(session("cel-cornell", **over), str(tmp_path / "b"))
    b.run(2, progress=False)
    c = Trainer(session("cel-cornell", **over), str(tmp_path / "b"))
    assert c.resume() is not None and c.iteration == 2
    c.run(4, progress=False)
    assert [r["loss"] for r in c.history] == [r["loss"] for r in a.history]


def _trained_in(tmp_path, d: dict, n_paths: int):
    """Train the run config ``d`` (a dict, written to tmp_path) for its iterations; returns
    ``n_paths`` fresh training paths and the cache's prediction at their vertices."""
    import yaml

    (tmp_path / "run.yaml").write_text(yaml.safe_dump(d))
    tr = Trainer(open_session(str(tmp_path / "run.yaml")), str(tmp_path))
    tr.run(progress=False)
    tp = tr.sampler.training_paths(n_paths, 99, 10 ** 6)
    return tp, tr.cache.query(tp.records)


@pytest.mark.slow
def test_cache_learns_the_furnace_radiance(tmp_path):
    """A diffuse sphere of albedo 0.5 under a constant sky of 1: I(v) = 0.5 everywhere on it."""
    d = {"scene": {"type": "scene", "sensor": camera([0, 0, 3], [0, 0, 0], fov=30, w=32, h=32, spp=1),
                   "sky": {"type": "constant", "radiance": 1.0},
                   "ball": {"type": "sphere", "radius": 1.0, "bsdf": {"type": "diffuse", "reflectance": 0.5}},
                   "integrator": {"type": "path", "max_depth": 6}},
         "training": {"iterations": 200, "paths_per_iter": 4096, "batch_size": 4096, "batches_per_iter": 8}}
    _, pred = _trained_in(tmp_path, d, 4096)
    assert np.mean(np.abs(pred - 0.5)) < 0.01  # 2 % of 0.5


@pytest.mark.slow
def test_bootstrapped_training_carries_every_bounce_inside_a_closed_furnace(tmp_path):
    """Inside an emitting sphere (Le = 1, albedo 0.5) every vertex sees the same I: with max_depth
    8 the first hit's I = sum_{k<8} 0.5^k = 1.9922. The one-step targets reach it only through the
    cache's own predictions at the deeper vertices, so a bias of the bootstrap shows here."""
    d = {"scene": {"type": "scene", "sensor": camera([0, 0, 0], [0, 0, 1], fov=60, w=32, h=32, spp=1),
                   "ball": {"type": "sphere", "radius": 1.0, "flip_normals": True,
                            "bsdf": {"type": "diffuse", "reflectance": 0.5},
                            "emitter": {"type": "area", "radiance": 1.0}},
                   "integrator": {"type": "path", "max_depth": 8}},
         "training": {"iterations": 150, "paths_per_iter": 4096, "batch_size": 4096, "batches_per_iter": 8}}
    tp, pred = _trained_in(tmp_path, d, 8192)
    first = tp.records.depth == 0
    truth = 2.0 * (1.0 - 0.5**8)
    assert abs(pred[first].mean() / truth - 1.0) < 0.005
    # Deeper vertices have fewer segments left: their I is smaller, and the cache knows the depth.
    last = tp.records.depth == 7
    assert abs(pred[last].mean() - 1.0) < 0.02  # only the emission is left at the last vertex


def test_td_lambda_targets_sum_along_the_path_and_keep_the_cache_at_styled_vertices(tmp_path):
    s = session("environment")  # unstyled: with lambda = 1 the targets are plain path sums
    tr = Trainer(s, str(tmp_path))
    tp = tr.sampler.training_paths(2048, 0, 0)
    rng = np.random.default_rng(0)
    p1, p2 = rng.uniform(0, 2, (2, len(tp.le), 3))
    t1, t2 = tr.sampler.targets(tp, p1, 1.0), tr.sampler.targets(tp, p2, 1.0)
    assert np.array_equal(t1, t2)
    # Lambda = 1 equals the recursion T_i = Le + D + E + beta (T_next - (1 - w) Le_next) done by hand.
    T = tp.le + tp.direct + tp.escaped
    for i in np.argsort(-tp.records.depth, kind="stable"):
        j = tp.nxt[i]
        if j >= 0:
            T[i] += tp.beta_next[i] * (T[j] - (1.0 - tp.w_bsdf[j]) * tp.le[j])
    assert np.allclose(t1, T, rtol=1e-12, atol=1e-12)
    # lambda blends the one-step bootstrap and the path sum linearly at the last step.
    half = tr.sampler.targets(tp, p1, 0.5)
    assert not np.allclose(half, t1) and not np.allclose(half, tr.sampler.targets(tp, p1, 0.0))
    # A styled next vertex contributes g(cache) whatever lambda is (cel at every depth).
    c = session("cel-cornell")
    trc = Trainer(c, str(tmp_path / "c"))
    tpc = trc.sampler.training_paths(2048, 0, 0)
    q1, q2 = rng.uniform(0, 2, (2, len(tpc.le), 3))
    nxt = tpc.nxt
    styled_next = (nxt >= 0) & (tpc.style[np.maximum(nxt, 0)] >= 0)
    assert styled_next.sum() > 1000
    a1, a0 = trc.sampler.targets(tpc, q1, 1.0), trc.sampler.targets(tpc, q1, 0.0)
    assert np.array_equal(a1[styled_next], a0[styled_next])
    assert not np.allclose(a1[styled_next], trc.sampler.targets(tpc, q2, 1.0)[styled_next])


def test_td_lambda_falls_to_zero_over_its_iterations_and_reaches_the_targets(tmp_path, monkeypatch):
    over = {"training.paths_per_iter": 128, "training.batch_size": 128, "training.batches_per_iter": 1,
            "training.td_lambda": 0.8, "training.td_lambda_iterations": 4}
    tr = Trainer(session("environment", **over), str(tmp_path))
    seen = []
    real = tr.sampler.targets
    monkeypatch.setattr(tr.sampler, "targets", lambda tp, pred, lam, *a: seen.append(lam) or real(tp, pred, lam, *a))
    tr.run(6, progress=False)
    assert np.allclose(seen, [0.8, 0.6, 0.4, 0.2, 0.0, 0.0])
    const = Trainer(session("environment", **{**over, "training.td_lambda_iterations": 0}), str(tmp_path / "c"))
    assert const.td_lambda() == 0.8


def test_cached_render_is_deterministic(tmp_path):
    s = session("cel-cornell", **{"training.paths_per_iter": 256, "training.batch_size": 256})
    tr = Trainer(s, str(tmp_path))
    tr.run(2, progress=False)
    a = CachedIntegrator(s.scene, s.tracer, s.styleset, s.cfg.exact, tr.cache, 4).render(2, 0).images()["rgb"]
    b = CachedIntegrator(s.scene, s.tracer, s.styleset, s.cfg.exact, tr.cache, 4).render(2, 0).images()["rgb"]
    assert np.array_equal(a, b) and np.all(np.isfinite(a)) and a.max() > 0


def test_bfloat16_inference_matches_float32_or_is_refused():
    spec = FeatureSpec([("position", 3), ("albedo", 3)], [[0, 0, 0], [1, 1, 1]])
    if not bf16_supported():
        with pytest.raises(ConfigError, match="bfloat16 inference needs"):
            NeuralRadianceCache(spec, bfloat16=True)
        return
    a = NeuralRadianceCache(spec, seed=3)
    b = NeuralRadianceCache(spec, seed=3, bfloat16=True)
    x = torch.rand(4096, 6)
    pa, pb = a.predict(x), b.predict(x)
    rel = ((pa - pb).abs() / (pa.abs() + 1e-2)).median()
    assert rel < 0.02


def test_checkpoint_writes_are_atomic(tmp_path):
    spec = FeatureSpec([("position", 3)], [[0, 0, 0], [1, 1, 1]])
    c = NeuralRadianceCache(spec)
    p = str(tmp_path / "c.ckpt")
    save_checkpoint(p, c, "h", {})
    assert os.listdir(tmp_path) == ["c.ckpt"]


def test_position_feature_maps_the_scene_bounds_to_0_and_1():
    from nlnrc_style.integrators.nrc import VertexRecords

    s = session("toon-metal-compare")  # glossy materials: wo is an input
    spec = FeatureSpec.for_scene(s.scene, s.styleset)
    lo, hi = s.scene.bounds
    p = np.stack([lo, hi, 0.5 * (lo + hi), np.array([lo[0], hi[1], lo[2]])])
    n = len(p)
    rec = VertexRecords(p=p, normal=np.tile([0.0, 0.0, 1.0], (n, 1)), wo=np.tile([0.0, 1.0, 0.0], (n, 1)),
                        roughness=np.zeros(n), albedo=np.zeros((n, 3)), depth=np.zeros(n, np.int64),
                        material=np.zeros(n, np.int64), shape=np.zeros(n, np.int64), flags=np.zeros(n, np.int64))
    x = spec.build(rec)[:, :3]
    pad = 2e-3  # the bounds are padded by 1e-3 of the extent
    assert np.allclose(x[0], 0.0, atol=pad) and np.allclose(x[1], 1.0, atol=pad)
    assert np.allclose(x[2], 0.5, atol=1e-6)
    assert np.allclose(x[3], [0.0, 1.0, 0.0], atol=pad)
    assert np.all((x >= 0) & (x <= 1))
    # Normal and wo: n * 0.5 + 0.5.
    full = spec.build(rec)
    assert np.allclose(full[0, 3:6], [0.5, 0.5, 1.0]) and np.allclose(full[0, 6:9], [0.5, 1.0, 0.5])


def test_training_target_holds_the_vertex_own_emission(tmp_path):
    """T_i = Le_i + D_i + E_i + beta (...): with no light sampling, no escape and no successor the
    target is the vertex's own emission, which is non-zero on the light."""
    s = session("cel-cornell")
    tr = Trainer(s, str(tmp_path))
    tp = tr.sampler.training_paths(2048, 0, 0)
    lit = tp.le.max(axis=1) > 0
    assert lit.sum() > 10
    T = tr.sampler.targets(tp, np.zeros_like(tp.le))
    # The rest of the target by hand (cache predicts 0: g(0) = 0 for cel).
    c = tr.sampler.cv_emission(tp.style, tp.le, tp.records)
    rest = tp.direct + tp.escaped
    has = tp.nxt >= 0
    rest[has] -= tp.beta_next[has] * ((1.0 - tp.w_bsdf[tp.nxt[has]])[:, None] * c[tp.nxt[has]])
    assert np.allclose(T - rest, tp.le)
    tp.direct[:] = 0.0
    tp.escaped[:] = 0.0
    tp.nxt[:] = -1
    assert np.array_equal(tr.sampler.targets(tp, np.ones_like(tp.le)), tp.le)


def test_compare_reports_what_both_sides_estimate():
    from training.compare import conventions

    c = conventions(session("cel-cornell", **{"cached.gather": 0}))
    assert c["stylize_emitters"] is True and c["max_depth"] == 8
    assert "inner_samples" in c["smooth_styled_vertices"] and c["rough_first_vertex"].startswith("g(cache(v))")
    split = conventions(session("cel-cornell", **{"cached.gather": 0, "cache.split_direct": True}))
    assert split["rough_first_vertex"].startswith("g(Le + mean of 16 lattice light samples + cache(v))")
