"""The SRE path tree: identity parity, convergence, theta values, bindings and path state, memory."""

import json
import os
import subprocess
import sys

import numpy as np
import pytest
from conftest import camera, cornell

from nlnrc_style.integrators import PathTracer, PathTreeIntegrator
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.styles import Style, make_style, register
from nlnrc_style.styles.binding import BindingSpec, StyleSet
from nlnrc_style.tracing import EmbreeTracer

RECORD: dict[str, list] = {}


@register
class Probe(Style):
    """Test style: identity that records the theta it was given (all fields declared)."""

    name = "probe_all"
    citation = "test"
    needs = frozenset({"position", "normal", "wo", "uv", "shape_id", "material_id", "depth", "occurrence",
                       "first_hit", "flags", "pixel"})

    def apply(self, I, theta):
        RECORD.setdefault(self.label, []).append({f: np.array(getattr(theta, f)) for f in self.needs})
        return I


@register
class ProbeDepth(Style):
    """Test style that declares only the depth."""

    name = "probe_depth"
    citation = "test"
    needs = frozenset({"depth"})

    def apply(self, I, theta):
        RECORD.setdefault(self.label, []).append({"depth": np.array(theta.depth)})
        return I


def tree(scene, styles, bindings, inner=(1,), estimator="direct", global_style=None):
    st = {k: make_style(v, f"styles.{k}", k) for k, v in styles.items()}
    ss = StyleSet(scene, st, [BindingSpec(**b) for b in bindings], global_style)
    return PathTreeIntegrator(scene, EmbreeTracer(scene), ss, ExactConfig(inner_samples=list(inner),
                                                                          estimator=estimator))


def collected(label):
    rows = RECORD.pop(label, [])
    if not rows:
        return {}
    return {k: np.concatenate([np.atleast_1d(r[k]) if r[k].ndim else np.full(1, r[k]) for r in rows])
            for k in rows[0]}


def mirror_scene(w=8, h=8):
    """Camera -> 45 degree mirror (shape 0) -> diffuse wall at x = 1.5 facing -x (shape 1)."""
    return load_scene_dict({
        "type": "scene", "sensor": camera([0, 0, 0], [0, 0, -1], fov=10, w=w, h=h, spp=2),
        "mirror_mat": {"type": "conductor"}, "wall_mat": {"type": "diffuse", "reflectance": 0.5},
        "mirror": {"type": "rectangle", "to_world": [{"translate": [0, 0, -1]}, {"rotate": {"axis": [0, 1, 0],
                   "angle": 45}}, {"scale": 0.5}], "bsdf": {"type": "ref", "id": "mirror_mat"}},
        "wall": {"type": "rectangle", "to_world": [{"translate": [1.5, 0, -1]}, {"rotate": {"axis": [0, 1, 0],
                 "angle": -90}}, {"scale": 2}], "bsdf": {"type": "ref", "id": "wall_mat"}},
        "sky": {"type": "constant", "radiance": 1.0},
        "integrator": {"type": "path", "max_depth": 4}})


def test_theta_fields_have_their_values_on_a_constructed_path():
    s = mirror_scene()
    it = tree(s, {"p": {"type": "probe_all"}}, [{"bsdf": "wall_mat", "style": "p"}])
    it.render(2, 0)
    r = collected("p")
    assert len(r["depth"]) > 0
    assert np.all(r["material_id"] == 1) and np.all(r["shape_id"] == 1)  # touches the wall only
    # Vertices seen through the mirror, plus light-sampling points? (the wall is not an emitter)
    assert np.all(r["depth"] == 1) and not np.any(r["first_hit"])
    assert np.allclose(r["position"][:, 0], 1.5, atol=1e-9)
    assert np.allclose(r["normal"], [-1, 0, 0], atol=1e-9)
    wo = r["wo"]
    assert np.allclose(np.linalg.norm(wo, axis=1), 1.0) and np.all(wo[:, 0] < -0.9)  # back toward the mirror
    assert np.all((r["uv"] >= 0) & (r["uv"] <= 1))
    assert np.all(r["occurrence"] == 1) and np.all(r["flags"] == 0)
    px = r["pixel"]
    assert np.all((px >= 0) & (px < 8))
    assert set(it.theta_computed) == set(Probe.needs)


def test_undeclared_fields_are_never_computed():
    s = mirror_scene()
    it = tree(s, {"d": {"type": "probe_depth"}}, [{"bsdf": "wall_mat", "style": "d"}])
    it.render(1, 0)
    assert set(it.theta_computed) == {"depth"} and collected("d")


def test_occurrence_counts_the_material_on_the_branch():
    d = {"type": "scene", "sensor": camera([0, 0, 0], [0, 0, -1], fov=60, w=4, h=4, spp=2),
         "box": {"type": "cube", "flip_normals": True, "bsdf": {"type": "diffuse", "id": "boxmat", "reflectance": 0.9},
                 "emitter": {"type": "area", "radiance": 0.5}},
         "integrator": {"type": "path", "max_depth": 4, "rr_depth": 100}}
    s = load_scene_dict(d)
    it = tree(s, {"p": {"type": "probe_all"}}, [{"shape": "box", "style": "p"}])
    it.render(2, 0)
    r = collected("p")
    # Every vertex (and every light-sampled emitter point) is the box's material.
    assert set(np.unique(r["depth"])) == {0, 1, 2, 3}
    assert np.array_equal(r["occurrence"], r["depth"] + 1)
    assert np.array_equal(r["first_hit"], r["depth"] == 0)


@pytest.mark.parametrize("then, expect_p, expect_q", [(None, 1, 0), ("disable", 0, 0), ("switch", 0, 1)])
def test_path_state_flags_reach_later_vertices(then, expect_p, expect_q):
    s = mirror_scene()
    b = {"bsdf": "mirror_mat", "style": "identity"}
    if then == "switch":
        b.update(then="switch", switch="q")
    elif then:
        b["then"] = then
    it = tree(s, {"p": {"type": "probe_all"}, "q": {"type": "probe_all"}}, [b, {"bsdf": "wall_mat", "style": "p"}])
    it.render(1, 0)
    p, q = collected("p"), collected("q")
    assert (len(p.get("depth", [])) > 0) == bool(expect_p)
    assert (len(q.get("depth", [])) > 0) == bool(expect_q)
    if expect_q:
        # Every later vertex (the wall, and the mirror when seen again) uses q; none at depth 0.
        assert np.all(q["depth"] >= 1) and np.all(q["flags"] == 2)  # switched to style index 1
        assert np.any((q["material_id"] == 1) & (q["depth"] == 1))


@pytest.mark.parametrize("then", ["enable", "switch"])
def test_a_later_binding_reenables_paths_that_an_earlier_one_disabled(then):
    """Camera -> mirror (styled, then: disable) -> wall (then: enable / switch) -> mirror again:
    the second mirror vertex is styled again. Every child of the first mirror vertex is disabled,
    which must not send them to the plain tracer (the cached side re-enables them too)."""
    s = mirror_scene()
    wall = {"bsdf": "wall_mat", "style": "identity", "then": then}
    if then == "switch":
        wall["switch"] = "q"
    it = tree(s, {"p": {"type": "probe_all"}, "q": {"type": "probe_all"}},
              [{"bsdf": "mirror_mat", "style": "p", "then": "disable"}, wall], inner=(16, 1))
    it.render(1, 0)
    p, q = collected("p"), collected("q")
    later = q if then == "switch" else p
    deep = later["depth"] >= 2 if later else np.zeros(0, bool)
    assert deep.sum() > 0, "no styled vertex after the re-enabling binding"
    assert np.all(later["material_id"][deep] == 0)
    assert np.all(later["flags"][deep] == (2 if then == "switch" else 0))
    # Between the disabling and the re-enabling vertex nothing is styled.
    assert not np.any(p["depth"] == 1)


def test_shape_binding_overrides_the_bsdf_binding():
    s = mirror_scene()
    it = tree(s, {"p": {"type": "probe_all"}, "q": {"type": "probe_depth"}},
              [{"bsdf": "wall_mat", "style": "p"}, {"shape": "wall", "style": "q"}])
    it.render(1, 0)
    assert not collected("p") and len(collected("q")["depth"]) > 0


def _stats_render(render, seeds):
    ims = np.stack([render(sd) for sd in seeds])
    return ims.mean(0), ims.std(0, ddof=1) / np.sqrt(len(seeds))


@pytest.mark.slow
def test_identity_styles_with_branching_reproduce_the_path_tracer(cornell_dict):
    s = cornell(cornell_dict, width=8, height=8, spp=1, max_depth=4, hide_emitters=True)
    pt = PathTracer(s, EmbreeTracer(s))
    ma, sa = _stats_render(lambda sd: pt.render(256, sd).images()["rgb"], range(8))
    it = tree(s, {"x": {"type": "identity"}}, [{"bsdf": b, "style": "x"} for b in ("white", "red", "green")],
              inner=(4, 2, 1))
    mb, sb = _stats_render(lambda sd: it.render(32, sd).images()["rgb"], range(100, 108))
    z = (mb - ma) / np.sqrt(sa**2 + sb**2)
    assert abs(z.mean()) < 0.35 and 0.6 < z.std() < 1.5 and np.mean(np.abs(z) > 4) < 0.01
    assert np.allclose(mb.mean(axis=(0, 1)), ma.mean(axis=(0, 1)), rtol=0.01)


@pytest.mark.slow
def test_cel_converges_to_a_high_n_reference(cornell_dict):
    s = cornell(cornell_dict, width=6, height=6, spp=4)
    styles = {"cel": {"type": "cel", "thresholds": [0.15, 0.5], "levels": [0.05, 0.3, 0.8]}}
    binds = [{"bsdf": b, "style": "cel", "then": "disable"} for b in ("white", "red", "green")]

    def img(n):
        return tree(s, styles, binds, inner=(n,)).render(4, 0).images()["rgb"]

    ref = img(512)
    err = [np.abs(img(n) - ref).mean() for n in (1, 4, 16, 64)]
    assert all(b < a for a, b in zip(err, err[1:], strict=False)), err
    assert err[-1] < 0.25 * err[0]


def test_polynomial_estimator_is_accepted_only_for_channelwise_styles(cornell_dict):
    from nlnrc_style.errors import ConfigError

    s = cornell(cornell_dict, width=4, height=4, spp=1)
    with pytest.raises(ConfigError, match="works with 'direct' only"):
        tree(s, {"c": {"type": "cel"}}, [{"bsdf": "white", "style": "c"}], estimator="chebyshev")
    it = tree(s, {"t": {"type": "tiedye"}}, [{"bsdf": "white", "style": "t", "then": "disable"}], inner=(8,),
              estimator="chebyshev")
    img = it.render(2, 0).images()
    assert np.all(np.isfinite(img["rgb"])) and img["style_evals"].mean() > 0


def test_tree_aovs_count_nodes_and_variance(cornell_dict):
    s = cornell(cornell_dict, width=4, height=4, spp=2, max_depth=3)
    it = tree(s, {"c": {"type": "cel"}}, [{"bsdf": b, "style": "c"} for b in ("white", "red", "green")],
              inner=(4, 2))
    img = it.render(2, 0).images()
    # Camera vertex + 4 children + 4 x 2 grandchildren per sample when everything hits.
    assert img["tree_nodes"].max() <= 1 + 4 + 8 and img["tree_nodes"].mean() > 5
    assert np.all(img["inner_variance"] >= 0) and img["inner_variance"].max() > 0


MEM_SCRIPT = r"""
import json, sys


def hwm_kb():
    # VmHWM is this process's own peak RSS (ru_maxrss would include the parent's from before exec).
    for line in open("/proc/self/status"):
        if line.startswith("VmHWM:"):
            return int(line.split()[1])

from nlnrc_style.render import BUILTIN_DIR
from nlnrc_style.scene.loader import load_scene_dict, read_config_file
from nlnrc_style.tracing import EmbreeTracer
from nlnrc_style.integrators import PathTreeIntegrator
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.styles import make_style
from nlnrc_style.styles.binding import BindingSpec, StyleSet
d = read_config_file(BUILTIN_DIR + "/cornell-box.yaml")
d["sensor"]["film"]["width"] = d["sensor"]["film"]["height"] = 64
s = load_scene_dict(d)
binds = [BindingSpec("c", bsdf=b) for b in ("white", "red", "green")]
ss = StyleSet(s, {"c": make_style({"type": "cel"}, "c", "c")}, binds, None)
it = PathTreeIntegrator(s, EmbreeTracer(s), ss, ExactConfig(inner_samples=[int(sys.argv[1]), 1]), batch_size=1 << 16)
it.warm_up()
base = hwm_kb()
it.render(16, 0)
print(json.dumps({"delta_kb": hwm_kb() - base}))
"""


@pytest.mark.slow
def test_peak_memory_does_not_grow_with_inner_samples():
    def delta(n):
        r = subprocess.run([sys.executable, "-c", MEM_SCRIPT, str(n)], capture_output=True, text=True,
                           env={**os.environ, "NUMBA_NUM_THREADS": "2"}, check=True)
        return json.loads(r.stdout.strip().splitlines()[-1])["delta_kb"]

    d4, d32 = delta(4), delta(32)
    # Batches of 65536 samples: storing all 32 children would need ~8x the memory of 4.
    assert d32 < 1.5 * d4 + 20000, (d4, d32)
    assert d4 > 10000  # the measurement sees the render's working memory (> 10 MB)


def test_path_tree_output_does_not_depend_on_batch_size(cornell_dict):
    s = cornell(cornell_dict, width=6, height=5, spp=2, max_depth=4)
    styles = {"c": {"type": "cel"}}
    binds = [{"bsdf": b, "style": "c"} for b in ("white", "red", "green")]
    a = tree(s, styles, binds, inner=(4, 2, 1)).render(2, 3).images()
    it = tree(s, styles, binds, inner=(4, 2, 1))
    it.batch_size = 8  # other batches and other groups of child indices
    b = it.render(2, 3).images()
    for k in ("rgb", "tree_nodes", "style_evals", "inner_variance"):
        assert np.array_equal(a[k], b[k]), k


def test_plain_children_in_worker_parts_match_the_general_route(cornell_dict):
    """Children that cannot be styled any more (cel at the first vertex only) are traced in
    worker parts; they must give what the general route (gather, one bounce, sub-paths) gives,
    for any thread count and part size."""
    from nlnrc_style.integrators import base
    from nlnrc_style.integrators.base import Workers

    s = cornell(cornell_dict, width=6, height=5, spp=2, max_depth=5, rr_depth=2)
    styles = {"c": {"type": "cel"}}
    binds = [{"bsdf": b, "style": "c", "then": "disable"} for b in ("white", "red", "green")]
    fused = tree(s, styles, binds, inner=(8,)).render(2, 7).images()
    general = tree(s, styles, binds, inner=(8,))
    general.fuse_plain_children = False
    ref = general.render(2, 7).images()
    assert np.count_nonzero(ref["rgb"]) > 0.5 * ref["rgb"].size
    assert np.allclose(fused["rgb"], ref["rgb"], rtol=1e-9, atol=1e-12)
    for k in ("tree_nodes", "style_evals"):
        assert np.array_equal(fused[k], ref[k]), k
    one = tree(s, styles, binds, inner=(8,))
    one.tracer, one.workers = EmbreeTracer(s, threads=1), Workers(1)
    old_part = base.PART
    base.PART = 37
    try:
        small = one.render(2, 7).images()
    finally:
        base.PART = old_part
    for k in ("rgb", "tree_nodes", "style_evals"):
        assert np.array_equal(fused[k], small[k]), k


def test_children_carry_eta_into_russian_roulette_on_both_routes():
    """Refracted children keep their relative IOR product for Russian roulette (survival uses
    max(beta) eta^2), on the worker-part route and on the general one alike."""
    from nlnrc_style.scene.loader import load_scene_file

    s = load_scene_file("configs/glass.yaml", {"sensor.film.width": 16, "sensor.film.height": 12,
                                               "integrator.rr_depth": 2})
    names = [m for m in s.materials.names if not m.startswith("_")]
    binds = [{"bsdf": b, "style": "c", "then": "disable"} for b in names]
    fused = tree(s, {"c": {"type": "cel"}}, binds, inner=(4,)).render(2, 3).images()
    general = tree(s, {"c": {"type": "cel"}}, binds, inner=(4,))
    general.fuse_plain_children = False
    ref = general.render(2, 3).images()
    assert np.allclose(fused["rgb"], ref["rgb"], rtol=1e-6, atol=1e-7)
    assert np.array_equal(fused["tree_nodes"], ref["tree_nodes"])


def test_theta_is_the_same_function_of_the_point_at_hits_and_at_light_samples():
    """Closed emissive cube styled at every vertex: the probe sees BSDF hits and light-sampled
    emitter points alike. uv is an affine function of the position on each face, and the normal is
    the face's; emitter points used to get their triangle's mean uv (and the geometric normal)."""
    d = {"type": "scene", "sensor": camera([0.1, 0, 0], [0.2, 0.3, -1], fov=60, w=4, h=4, spp=2),
         "box": {"type": "cube", "flip_normals": True, "bsdf": {"type": "diffuse", "id": "boxmat", "reflectance": 0.5},
                 "emitter": {"type": "area", "radiance": 0.5}},
         "integrator": {"type": "path", "max_depth": 3, "rr_depth": 100}}
    s = load_scene_dict(d)
    it = tree(s, {"p": {"type": "probe_all"}}, [{"shape": "box", "style": "p"}], inner=(2, 1))
    it.render(2, 0)
    r = collected("p")
    face = np.argmax(np.abs(r["normal"]), axis=1) * 2 + (r["normal"].max(axis=1) > 0.5)
    assert len(np.unique(face)) == 6 and np.allclose(np.abs(r["normal"]).max(axis=1), 1.0)
    for f in np.unique(face):
        g = face == f
        A = np.c_[r["position"][g], np.ones(g.sum())]
        coef, *_ = np.linalg.lstsq(A, r["uv"][g], rcond=None)
        assert np.abs(A @ coef - r["uv"][g]).max() < 1e-6, f
        # The face's inward normal: -sign(position) along its axis.
        ax = int(f) // 2
        assert np.all(np.sign(r["normal"][g, ax]) == -np.sign(r["position"][g, ax]))
