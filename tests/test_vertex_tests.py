"""Vertex tests (issue 11, item 4): styles that run at a vertex before it branches and may end
the path with a colour or scale its throughput; several compose by priority, they reach
vertices with no material style, and no fused route skips them."""

import numpy as np
import pytest
from golden import FakeCache, _cfg, _prepare

from nlnrc_style.errors import ConfigError
from nlnrc_style.integrators import CachedIntegrator, NRCSampler, PathTreeIntegrator
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.styles import Style, make_style, register
from nlnrc_style.styles.base import VertexTestParams, VertexTestResult
from nlnrc_style.styles.binding import BindingSpec, StyleSet

SEEN: dict[str, list] = {}


class EndParams(VertexTestParams):
    shape: int = 0
    colour: list[float] = [0.0, 0.0, 0.0]


class NoopParams(VertexTestParams):
    scale: float = 1.0


class _Probe(Style):
    citation = "test"
    vertex_test = True


@register
class EndOnShape(_Probe):
    """Test-only vertex test: ends every path that reaches shape ``shape`` with ``colour``."""

    name, Params, needs = "test_end_on_shape", EndParams, frozenset({"shape_id"})

    def test(self, theta, u):
        end = theta.shape_id == self.p.shape
        return VertexTestResult(end, np.tile(self.p.colour, (len(end), 1)))


@register
class Noop(_Probe):
    """Test-only vertex test that ends nothing, scales by ``scale`` and records what it saw."""

    name, Params, needs, n_random = "test_noop", NoopParams, frozenset({"depth"}), 2

    def test(self, theta, u):
        SEEN.setdefault(self.label, []).append((np.array(theta.depth), u.copy()))
        n = len(theta.depth)
        return VertexTestResult(np.zeros(n, bool), np.zeros((n, 3)), np.full((n, 3), self.p.scale))


def styleset(run, extra: dict, bindings=(), tests=(), global_style=None):
    styles = {name: s for name, s in zip(run.styleset.names, run.styleset.styles, strict=True)}
    styles.update({k: make_style(v, f"styles.{k}", k) for k, v in extra.items()})
    binds = [BindingSpec(**b) for b in bindings]
    return StyleSet(run.scene, styles, binds, global_style, tests=tests)


def shape_index(scene, name):
    return next(i for i, s in enumerate(scene.shapes) if s.name == name)


def test_a_test_that_does_nothing_changes_nothing_and_runs_where_fused_routes_would():
    """cel at the first vertex, then disabled: without tests the children are fused plain paths.
    A global no-op test keeps them on the general route (it sees depths > 0) and the image stays
    what the fused route gives (to rounding: the general route sums in another order)."""
    run = _prepare(_cfg("cel-compare.yaml"), {"exact.inner_samples": [4]})
    base = PathTreeIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact).render(2, 3).images()
    SEEN.clear()
    ss = styleset(run, {"noop": {"type": "test_noop"}}, run_bindings(run), tests=["noop"])
    img = PathTreeIntegrator(run.scene, run.tracer, ss, run.cfg.exact).render(2, 3).images()
    depths = np.concatenate([d for d, _ in SEEN["noop"]])
    assert depths.max() >= 3 and np.count_nonzero(depths == 0) > 0
    u = np.concatenate([u for _, u in SEEN["noop"]])
    assert u.shape[1] == 2 and 0.45 < u.mean() < 0.55
    assert np.allclose(img["rgb"], base["rgb"], rtol=1e-9, atol=1e-12)


def run_bindings(run):
    # The run's own bindings, as BindingSpec keyword dicts.
    return [b.model_dump() for b in run.cfg.bindings]


@pytest.mark.parametrize("mode", ["exact", "cached"])
def test_a_path_ended_at_the_camera_vertex_shows_the_tests_colour(mode):
    run = _prepare("cornell-box")
    sc = run.scene
    target = shape_index(sc, "small-box")
    col = [0.25, 0.5, 1.0]
    ss = styleset(run, {"line": {"type": "test_end_on_shape", "shape": target, "colour": col}}, tests=["line"])
    exact = ExactConfig()
    integ = (PathTreeIntegrator(sc, run.tracer, ss, exact) if mode == "exact"
             else CachedIntegrator(sc, run.tracer, ss, exact, FakeCache(), gather=2))
    img = integ.render(1, 0).images()
    on = img["shape_id"] == target
    assert on.sum() > 10
    assert np.allclose(img["rgb"][on], col, atol=1e-6)
    assert np.all(np.abs(img["rgb"][~on & (img["shape_id"] >= 0)] - col).max(axis=1) > 1e-3)


def test_tests_compose_bound_first_then_by_priority_and_bindings_restrict_them():
    """Material-bound tests run before the global ones (issue 12: material-bound line styles,
    then the line dictionary), each group in decreasing priority."""
    run = _prepare("cornell-box")
    sc = run.scene
    box = shape_index(sc, "small-box")
    wall = shape_index(sc, "red-wall")
    extra = {"low": {"type": "test_end_on_shape", "shape": box, "colour": [1, 0, 0], "priority": 0},
             "high": {"type": "test_end_on_shape", "shape": box, "colour": [0, 1, 0], "priority": 5},
             "wall": {"type": "test_end_on_shape", "shape": wall, "colour": [0, 0, 1]}}
    ss = styleset(run, extra, bindings=[{"bsdf": "white", "style": "wall"}], tests=["low", "high"])
    assert [ss.names[k] for k, _, _ in ss.tests] == ["wall", "high", "low"]
    img = PathTreeIntegrator(sc, run.tracer, ss, ExactConfig()).render(1, 0).images()
    assert np.allclose(img["rgb"][img["shape_id"] == box], [0, 1, 0], atol=1e-6)
    # The red wall's BSDF is 'red', not 'white': the bound test does not run there.
    assert not np.allclose(img["rgb"][img["shape_id"] == wall], [0, 0, 1], atol=1e-3)


def test_training_paths_give_an_ended_vertex_to_its_parent_not_to_the_cache():
    run = _prepare("cornell-box")
    sc = run.scene
    wall = shape_index(sc, "red-wall")
    ss = styleset(run, {"line": {"type": "test_end_on_shape", "shape": wall, "colour": [2.0, 2.0, 2.0]}},
                  tests=["line"])
    tp = NRCSampler(sc, run.tracer, ss, ExactConfig()).training_paths(2048, 0, 0)
    assert not np.any(tp.records.shape == wall)
    fixed = np.abs(tp.fixed).sum(axis=1) > 0
    assert fixed.sum() > 20
    T = NRCSampler(sc, run.tracer, ss, ExactConfig()).targets(tp, FakeCache().query(tp.records))
    assert np.all(T[fixed] >= tp.fixed[fixed] - 1e-12)


def test_a_test_binding_that_writes_path_state_is_refused():
    run = _prepare("cornell-box")
    with pytest.raises(ConfigError, match="vertex test"):
        styleset(run, {"line": {"type": "test_end_on_shape"}}, bindings=[{"bsdf": "white", "style": "line",
                                                                          "then": "disable"}])
    with pytest.raises(ConfigError, match="not a vertex-test style"):
        styleset(run, {"c": {"type": "cel"}}, tests=["c"])
