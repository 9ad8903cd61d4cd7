"""Smaller properties: YAML merge keys, old checkpoints, cache diffs, the power series per channel."""

import numpy as np
import pytest
import torch

from cache.model import cache_cfg_diff, load_checkpoint
from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.loader import read_config_file
from nlnrc_style.styles import make_style
from nlnrc_style.styles.estimators import PowerSeries


def test_yaml_merge_keys_still_load(tmp_path):
    p = tmp_path / "m.yaml"
    p.write_text("base: &b {type: diffuse, reflectance: 0.5}\nother: {<<: *b, reflectance: 0.3}\n")
    assert read_config_file(str(p))["other"] == {"type": "diffuse", "reflectance": 0.3}


def test_a_checkpoint_with_numpy_values_is_refused_in_one_line(tmp_path):
    ck = tmp_path / "old.ckpt"
    torch.save({"format": "nlnrc-style-cache-1", "step": np.int64(3)}, ck)  # what older versions wrote
    with pytest.raises(ConfigError) as e:
        load_checkpoint(str(ck))
    assert "retrain" in str(e.value) and len(str(e.value).splitlines()) == 1


def test_cache_diff_names_every_key_in_full():
    d = cache_cfg_diff({"network": {"n_neurons": 64, "n_hidden_layers": 4}},
                       {"network": {"n_neurons": 32, "n_hidden_layers": 2}})
    assert d == "cache.network.n_neurons 64 -> 32, cache.network.n_hidden_layers 4 -> 2"


def test_power_series_falls_back_per_channel():
    """A black channel (every sample 0) falls back to h(0) = 0 alone; the lit ones keep the series."""
    g = make_style({"type": "gamma", "gamma": 2.2}, "s", "g")
    est = PowerSeries(g.taylor, fallback=g.scalar)
    rng = np.random.default_rng(3)
    n = 20000
    st = est.begin(n, np.arange(n, dtype=np.uint64))
    cnt = est.counts(st)
    for j in range(int(cnt.max())):
        sel = np.flatnonzero(cnt > j)
        est.push(st, j, np.concatenate([rng.uniform(0.8, 1.2, (len(sel), 2)), np.zeros((len(sel), 1))], 1), sel)
    out = est.finish(st)
    assert np.all(out[:, 2] == 0.0)
    assert est.last_fallbacks < 1.05 * n  # the black channel, hardly any lit one
    direct = g.scalar(st["m_mean"])  # what a whole-node fallback returns
    assert np.mean(np.isclose(out[:, 0], direct[:, 0])) < 0.1
    se = out[:, :2].std(0) / np.sqrt(n)
    assert np.all(np.abs(out[:, :2].mean(0) - 1.0) < 4 * se + 1e-3)


def test_frame_kinds_agree_between_scene_and_kernels():
    from nlnrc_style import scene
    from nlnrc_style.kernels import path_kernels as K

    assert (K.FRAME_MESH, K.FRAME_SPHERE, K.FRAME_DISK) == (scene.FRAME_MESH, scene.FRAME_SPHERE, scene.FRAME_DISK)


@pytest.mark.parametrize("field, match", [("aux_frame", "is read by vertex tests"),
                                          ("probe_reserved", "is reserved and not built yet"),
                                          ("curvature", "does not exist")])
def test_a_style_reading_an_unbuilt_or_unknown_theta_field_is_refused(field, match, monkeypatch):
    from nlnrc_style.styles import base

    # No field is reserved now (lifted_s is read by the tone styles): a probe field stands in.
    monkeypatch.setitem(base.THETA_FIELDS, "probe_reserved", "a reserved field of this test")
    monkeypatch.setattr(base, "RESERVED_THETA_FIELDS", frozenset({"probe_reserved"}))

    class Probe(base.Style):
        name = f"probe_{field}"
        Params = base.StyleParams
        needs = frozenset({field})

        def apply(self, I, theta):
            return I

    monkeypatch.setitem(base._REGISTRY, Probe.name, Probe)  # registered for this test only

    with pytest.raises(ConfigError, match=f"styles.p: the style reads theta field '{field}', which {match}"):
        make_style({"type": f"probe_{field}"}, "styles.p")


def test_theta_raises_on_a_field_it_does_not_build(monkeypatch):
    from nlnrc_style.integrators import vertex
    from nlnrc_style.integrators.vertex import VertexRecords

    # No field is reserved now (lifted_s is read by the tone styles): a probe field stands in.
    monkeypatch.setattr(vertex, "RESERVED_THETA_FIELDS", frozenset({"probe_reserved"}))

    rec = VertexRecords(p=np.zeros((1, 3)), depth=np.zeros(1, np.int64))
    # Records built without columns still know how many vertices they hold (theta.n).
    assert VertexRecords(n=3).theta([]).n == 3 and len(VertexRecords(n=3).take(np.array([0, 2]))) == 2
    assert rec.theta(["position", "first_hit"]).first_hit.tolist() == [True]
    with pytest.raises(ValueError, match="probe_reserved.*reserved"):
        rec.theta(["probe_reserved"])
    with pytest.raises(ValueError, match="'aux_frame' was not built"):
        rec.theta(["aux_frame"])
    with pytest.raises(ValueError, match="unknown"):
        rec.theta(["nonsense"])
    with pytest.raises(ValueError, match="'normal' was not built"):
        rec.theta(["normal"])
