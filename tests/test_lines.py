"""Feature lines (issue 12, LLaT supplemental S1): auxiliary frames, the pair search, the line
dictionary, and lines in the plain, exact and cached renders."""

from __future__ import annotations

import math
import os
import tempfile

import numpy as np
import pytest
import yaml
from golden import FakeCache

from nlnrc_style.errors import ConfigError
from nlnrc_style.integrators import CachedIntegrator, PathTreeIntegrator
from nlnrc_style.integrators.base import offset_camera
from nlnrc_style.integrators.batch import PathBatch
from nlnrc_style.kernels import line_kernels as LK
from nlnrc_style.lines.layout import Layout as L
from nlnrc_style.render import RenderOptions, integrator_of, resolve_run
from nlnrc_style.run_config import ExactConfig

HERE = os.path.dirname(os.path.abspath(__file__))
BLACK = {"type": "diffuse", "reflectance": 0.0}


def resolve(cfg: dict, width=96, height=96, spp=4, mode=None):
    fd, path = tempfile.mkstemp(suffix=".yaml", dir=HERE)
    with os.fdopen(fd, "w") as f:
        yaml.safe_dump(cfg, f)
    try:
        return resolve_run(path, RenderOptions(spp=spp, width=width, height=height, seed=3, mode=mode))
    finally:
        os.unlink(path)


def sphere_scene(origin, target, extra=None, fov=30.0):
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 4},
         "sensor": {"type": "perspective", "fov": fov,
                    "to_world": {"lookat": {"origin": list(origin), "target": list(target), "up": [0, 1, 0]}},
                    "film": {"type": "hdrfilm", "width": 96, "height": 96}},
         "ball": {"type": "sphere", "center": [0, 1.5, 0], "radius": 0.5, "bsdf": BLACK}}
    d.update(extra or {})
    return d


def line_type(**kw):
    t = {"metric": "shape", "stencil": {"type": "disk", "radius": 3.0}, "comparisons": 16,
         "appearance": {"type": "constant", "colour": [1.0, 1.0, 1.0]}}
    t.update(kw)
    return t


def lines_cfg(scene, types, **kw):
    lines = {"types": types, "reference_width": None, "n_aux": 16}
    lines.update(kw)
    return {"scene": scene, "lines": lines}


# -- auxiliary frames --------------------------------------------------------------------------
def test_zero_offsets_reproduce_the_base_path_bit_for_bit():
    """With every offset 0 (a disk of radius 0) the auxiliary paths are the base path: the same
    camera ray, then through a mirror (delta), a rough metal (half-vector transport) and a diffuse
    floor (minimal rotation) the same points, normals and directions, bit for bit."""
    scene = sphere_scene([0, 1.2, 5], [0, 0.6, 0], {
        "ball": {"type": "sphere", "center": [0, 1.0, 0], "radius": 0.6,
                 "bsdf": {"type": "roughconductor", "alpha": 0.3, "distribution": "ggx"}},
        "mirror": {"type": "rectangle", "to_world": [{"translate": [0, 0, -1.5]}, {"scale": 3}],
                   "bsdf": {"type": "conductor"}},
        "floor": {"type": "rectangle", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": -90}}, {"scale": 4}],
                  "bsdf": {"type": "diffuse", "reflectance": 0.5}},
        "sky": {"type": "constant", "radiance": 1.0}})
    run = resolve(lines_cfg(scene, [line_type(depths=[0, 1, 2, 3])]), 24, 24, 2)
    it = PathTreeIntegrator(run.scene, run.tracer, run.styleset, ExactConfig(inner_samples=[1]))
    it.blocks.spec.radius = 0.0
    it.trace_samples(np.arange(24 * 24 * 2), 2, 0)
    pool = it.blocks.pool
    L = it.blocks.spec.layout  # noqa: N806  (the frames' own layout)
    f = pool.data[:pool.size].reshape(pool.size, L.WIDTH, -1)
    at = pool.depth[:pool.size]
    # Vertex nodes (a camera node holds offsets only).
    f, at = f[pool.parent[:pool.size] >= 0], at[pool.parent[:pool.size] >= 0]
    valid = f[:, L.VALID, 1:] > 0
    deep = np.nonzero((at >= 1) & f[:, L.HIT, 0].astype(bool))[0]
    assert len(deep) > 100 and valid[deep].all(), "auxiliary paths were dropped at a zero offset"
    for c in (L.P, L.P + 1, L.P + 2, L.N, L.N + 1, L.N + 2, L.D, L.D + 1, L.D + 2, L.SHAPE, L.DIST, L.TRI):
        base = f[:, c, :1]
        assert np.array_equal(np.where(valid, f[:, c, 1:], base), np.broadcast_to(base, valid.shape)), c
    # The three kinds of events were all crossed: the frames reach depth 3.
    assert at.max() >= 3


def test_camera_offsets_keep_the_lens_sample():
    """An auxiliary camera ray shares its base ray's lens point: under depth of field both start
    from the same point of the aperture (the ray origin less its near-clip advance), and their
    directions differ."""
    from nlnrc_style.integrators.stats import RenderStats

    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    scene["sensor"].update({"type": "thinlens", "aperture_radius": 0.2, "focus_distance": 5.0})
    run = resolve({"scene": scene}, 16, 16, 1)
    cam = run.scene.camera
    camera = offset_camera(run.scene, np.arange(64), 1, 0, RenderStats())

    def lens_point(off):
        o, d = camera(np.arange(64), off)[:2]
        return o - d * (cam.near_clip / (d @ cam.forward))[:, None], d

    l0, d0 = lens_point(np.zeros((64, 2)))
    l1, d1 = lens_point(np.full((64, 2), 1.5))
    assert np.linalg.norm(l0 - cam.origin, axis=1).max() > 1e-2  # the aperture is used
    assert np.allclose(l0, l1, atol=1e-9)
    assert np.all(np.einsum("ij,ij->i", d0, d1) < 1.0 - 1e-9)


def test_the_compiled_first_frames_hold_the_stratified_offsets():
    """line_kernels.first_frames draws lines.stencil.stratified_disk's offsets (same uniforms: the
    child stream of the path key) into the frames of the first vertices."""
    from nlnrc_style import rng
    from nlnrc_style.lines.frames import SALT_AUX
    from nlnrc_style.lines.stencil import stratified_disk

    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    run = resolve(lines_cfg(scene, [line_type()]), 16, 16, 2)
    it = PathTreeIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact)
    flat = np.arange(0, 512, 3)
    it.trace_samples(flat, 2, 0)
    pool = it.blocks.pool
    first = np.nonzero((pool.parent[:pool.size] >= 0) & (pool.depth[:pool.size] == 0))[0]
    assert len(first) == len(flat)
    f = it.blocks.spec.store()[first]
    keys = it.camera_rays(flat, 2, 0)[5][pool.parent[first]]  # camera node i is sample i
    keys = rng.child_key(keys, 0, salt=SALT_AUX)
    u1 = np.stack([rng.uniform(keys, 2 * j) for j in range(16)], axis=1)
    u2 = np.stack([rng.uniform(keys, 2 * j + 1) for j in range(16)], axis=1)
    off = stratified_disk(u1, u2, 16, it.blocks.spec.radius)
    L = it.blocks.spec.layout  # noqa: N806
    assert np.allclose(f[:, L.OFF:L.OFF + 2, 1:].transpose(0, 2, 1), off, atol=1e-12, rtol=0)
    assert np.all(f[:, L.OFF:L.OFF + 2, 0] == 0)


def test_children_share_the_frames_of_their_vertex():
    """A styled first vertex with N = 8 children: the frame of that vertex is stored once and its
    8 children reference it (memory O(N_aux x depth) per path, not x N_d)."""
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0], {"sky": {"type": "constant", "radiance": 1.0}})
    scene["ball"]["bsdf"] = {"type": "diffuse", "reflectance": 0.5}
    cfg = lines_cfg(scene, [line_type(depths=[0, 1], stencil={"type": "disk", "radius": 1.0})])
    cfg["styles"] = {"cel": {"type": "cel", "thresholds": [0.5], "levels": [0.2, 0.8]}}
    cfg["global_style"] = "cel"
    run = resolve(cfg, 48, 48, 1)
    it = PathTreeIntegrator(run.scene, run.tracer, run.styleset, ExactConfig(inner_samples=[8, 1]))
    n = 48 * 48
    it.trace_samples(np.arange(n), 1, 0)
    pool = it.blocks.pool
    depth = pool.depth[:pool.size]
    parent = pool.parent[:pool.size]
    n_first = int((depth == 0).sum())
    assert n_first == 2 * n  # a camera node and a first-vertex node per sample
    # Depth-1 nodes: one per child of a styled vertex, each pointing at its vertex's node.
    kids = np.nonzero(depth == 1)[0]
    assert len(kids) > 800
    counts = np.bincount(parent[kids], minlength=pool.size)
    assert counts.max() == 8


# -- the pair search -----------------------------------------------------------------------------
def synthetic(m, n_aux, rng, p_hit=0.5):
    """Frames with random hits and offsets in a disk of radius 2."""
    data = np.zeros((m, L.WIDTH, n_aux + 1))
    data[:, L.VALID] = 1.0
    data[:, L.HIT] = rng.random((m, n_aux + 1)) < p_hit
    r = 2.0 * np.sqrt(rng.random((m, n_aux)))
    a = rng.random((m, n_aux)) * 2 * math.pi
    data[:, L.OFF, 1:], data[:, L.OFF + 1, 1:] = r * np.cos(a), r * np.sin(a)
    return data


@pytest.mark.parametrize("n", [1, 4, 16])
def test_the_expected_line_weight_is_M_to_the_n(n):
    """On a fixed frame, E[W] = M^n with M the fraction of candidate pairs that straddle no line
    (all pairs enumerated), for the 'hit' metric."""
    rng = np.random.default_rng(1)
    frame = synthetic(1, 7, rng, 0.3)
    hit = frame[0, L.HIT].astype(bool)
    pairs = [(a, b) for a in range(8) for b in range(8) if a != b]
    M = np.mean([hit[a] == hit[b] for a, b in pairs])
    trials = 40000
    store = np.repeat(frame, trials, axis=0)
    u = rng.random((trials, 1 + 2 * n))
    fired, _ = LK.search(store, LK.FULL, np.arange(trials), *LK.EVERYWHERE, u, float(n), False,
                         LK.METRIC_CODES["hit"], 1.0, 0.0, 0.0, np.zeros(1))
    w = 1.0 - fired.mean()
    se = math.sqrt(M ** n * (1 - M ** n) / trials)
    assert abs(w - M ** n) < 5 * se + 1e-9, (w, M ** n)


def test_a_fractional_count_is_rounded_stochastically():
    """n = 2.25: E[W] = 0.75 M^2 + 0.25 M^3."""
    rng = np.random.default_rng(2)
    frame = synthetic(1, 5, rng, 0.5)
    hit = frame[0, L.HIT].astype(bool)
    M = np.mean([hit[a] == hit[b] for a in range(6) for b in range(6) if a != b])
    trials = 40000
    u = rng.random((trials, 1 + 2 * 3))
    fired, _ = LK.search(np.repeat(frame, trials, axis=0), LK.FULL, np.arange(trials), *LK.EVERYWHERE, u, 2.25,
                         False, LK.METRIC_CODES["hit"], 1.0, 0.0, 0.0, np.zeros(1))
    want = 0.75 * M ** 2 + 0.25 * M ** 3
    assert abs((1 - fired.mean()) - want) < 0.012


def test_a_finite_difference_never_exceeds_the_fields_lipschitz_bound():
    """Depth along camera rays to a tilted plane, offsets in a 3-pixel disk: every two-point
    slope |d(u) - d(v)| / |u - v| is at most the largest gradient of d over the disk (S1.2),
    and the largest slope comes close to it."""
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    run = resolve({"scene": scene}, 64, 64, 1)
    sc = run.scene
    from nlnrc_style.integrators.stats import RenderStats

    n0 = np.array([0.3, 0.8, 0.52])
    n0 /= np.linalg.norm(n0)
    p0 = np.array([0.0, 1.5, -2.0])
    pix = 40 * 64 + 20
    cam = offset_camera(sc, np.array([pix]), 1, 0, RenderStats())

    def depth(off):
        o, d = cam(np.zeros(1, np.int64), off)[:2]
        return ((p0 - o) @ n0) / (d @ n0)

    rng = np.random.default_rng(5)
    r = 3.0 * np.sqrt(rng.random(400))
    a = rng.random(400) * 2 * math.pi
    off = np.stack([r * np.cos(a), r * np.sin(a)], axis=1)
    dep = depth(off)
    # The gradient's largest norm over the disk (central differences on a fine set of points).
    h = 1e-4
    gx = (depth(off + [h, 0]) - depth(off - [h, 0])) / (2 * h)
    gy = (depth(off + [0, h]) - depth(off - [0, h])) / (2 * h)
    sup = np.sqrt(gx ** 2 + gy ** 2).max() * (1 + 1e-3)
    i, j = np.triu_indices(400, 1)
    slope = np.abs(dep[i] - dep[j]) / np.linalg.norm(off[i] - off[j], axis=1)
    assert slope.max() <= sup
    assert slope.max() > 0.9 * sup


# -- lines in images -------------------------------------------------------------------------------
def silhouette_distance(sc, centre, radius, spp_jitter=False):
    """Signed distance in pixels of each pixel centre to the image of a sphere's silhouette
    (positive outside), from the ray-to-centre distance and its image gradient."""
    from nlnrc_style.integrators.stats import RenderStats

    w, h = sc.width, sc.height
    pix = np.arange(w * h)
    cam = offset_camera(sc, pix, 1, 0, RenderStats())
    # Pixel centres: undo the jitter of the key by asking for the ray with the jitter's negative.
    from nlnrc_style import rng

    key = cam(pix, np.zeros((w * h, 2)))[5]
    centre_off = (np.stack([pix % w, pix // w], axis=1) + 0.5
                  - sc.camera.film_points(pix, rng.uniform(key, 0), rng.uniform(key, 1)))

    def dist(off):
        o, d = cam(pix, centre_off + off)[:2]
        oc = np.asarray(centre) - o
        return np.linalg.norm(oc - (oc * d).sum(1)[:, None] * d, axis=1) - radius

    e = 1e-3
    g = np.hypot((dist(np.array([e, 0])) - dist(np.array([-e, 0]))) / (2 * e),
                 (dist(np.array([0, e])) - dist(np.array([0, -e]))) / (2 * e))
    return (dist(np.zeros(2)) / np.maximum(g, 1e-12)).reshape(h, w)


def band_half_width(radius: float, n: int) -> float:
    """Where the detection probability 1 - M(delta)^n of a straight edge at distance delta from
    the base point falls to 1/2, for n comparisons over 16 stratified offsets in a disk."""
    from nlnrc_style.lines.stencil import stratified_disk

    g = np.random.default_rng(9)
    trials = 4000
    off = stratified_disk(g.random((trials, 16)), g.random((trials, 16)), 16, radius)
    off = np.concatenate([np.zeros((trials, 1, 2)), off], axis=1)
    phi = g.random(trials) * 2 * math.pi
    proj = off[..., 0] * np.cos(phi)[:, None] + off[..., 1] * np.sin(phi)[:, None]
    lo, hi = 0.0, radius
    for _ in range(30):
        mid = 0.5 * (lo + hi)
        side = proj > mid
        data = np.zeros((trials, L.WIDTH, 17))
        data[:, L.VALID] = 1.0
        data[:, L.HIT] = side
        data[:, L.OFF:L.OFF + 2] = off.transpose(0, 2, 1)
        fired, _ = LK.search(data, LK.FULL, np.arange(trials), *LK.EVERYWHERE, g.random((trials, 1 + 2 * n)),
                             float(n), False, LK.METRIC_CODES["hit"], 1.0, 0.0, 0.0, np.zeros(1))
        lo, hi = (mid, hi) if fired.mean() > 0.5 else (lo, mid)
    return 0.5 * (lo + hi)


def iou(a: np.ndarray, b: np.ndarray) -> float:
    return float((a & b).sum() / max((a | b).sum(), 1))


def test_a_silhouette_line_matches_the_analytic_silhouette():
    """A black sphere in the dark, white lines (shape metric): the pixels where the line shows
    are the band around the sphere's projected outline that the pair search predicts (IoU >=
    0.85), on both sides of the outline (the background side is found from misses)."""
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    run = resolve(lines_cfg(scene, [line_type()]), 96, 96, 32)
    img = integrator_of(run).render(32, 1).images()["rgb"][..., 0]
    sd = silhouette_distance(run.scene, [0, 1.5, 0], 0.5)
    want = np.abs(sd) < band_half_width(3.0, 16)
    got = img > 0.5
    assert iou(got, want) >= 0.85, iou(got, want)
    assert got[sd > 1].sum() > 50 and got[sd < -1].sum() > 50


def test_a_silhouette_line_is_seen_in_a_planar_mirror():
    """The same sphere above a floor mirror, lines detected at depth 1 only: the reflected
    outline is the mirror image's analytic silhouette (IoU >= 0.8); no line is drawn at the
    sphere seen directly."""
    scene = sphere_scene([0, 1.0, 6], [0, 0.0, 0], {
        "mirror": {"type": "rectangle", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": -90}}, {"scale": 6}],
                   "bsdf": {"type": "conductor"}}}, fov=40)
    run = resolve(lines_cfg(scene, [line_type(depths=[1])]), 96, 96, 32)
    img = integrator_of(run).render(32, 1).images()
    rgb, shape = img["rgb"][..., 0], img["shape_id"]
    sd = silhouette_distance(run.scene, [0, -1.5, 0], 0.5)
    mirror = run.scene.shapes.index(next(s for s in run.scene.shapes if s.name == "mirror"))
    on_mirror = np.abs(shape - mirror) < 0.5
    want = (np.abs(sd) < band_half_width(3.0, 16)) & on_mirror
    got = (rgb > 0.5) & on_mirror
    assert iou(got, want) >= 0.8, iou(got, want)
    assert rgb[~on_mirror].max() < 0.05


def test_plain_and_exact_renders_agree_without_a_nonlinear_style():
    """Lines are linear blends: the plain render (tests on the path tree's general route, no
    material style) and the exact render of the same run give the same image."""
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0], {"sky": {"type": "constant", "radiance": 0.5}})
    scene["ball"]["bsdf"] = {"type": "diffuse", "reflectance": 0.6}
    cfg = lines_cfg(scene, [line_type(appearance={"type": "constant", "colour": [0.1, 0.0, 0.4]})])
    a = integrator_of(resolve(cfg, 32, 32, 2, mode="plain")).render(2, 4).images()["rgb"]
    b = integrator_of(resolve(cfg, 32, 32, 2, mode="exact")).render(2, 4).images()["rgb"]
    assert np.array_equal(a, b)
    assert np.any(np.all(np.abs(a - [0.1, 0.0, 0.4]) < 1e-6, axis=-1))


def test_lines_reach_the_cached_render():
    """The cached render evaluates lines geometrically outside the cache: its line pixels are the
    exact render's (constant line colour, same camera samples)."""
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0], {"sky": {"type": "constant", "radiance": 0.5}})
    scene["ball"]["bsdf"] = {"type": "diffuse", "reflectance": 0.6}
    cfg = lines_cfg(scene, [line_type(appearance={"type": "constant", "colour": [0.0, 1.0, 0.0]})])
    run = resolve(cfg, 32, 32, 4, mode="exact")
    ex = PathTreeIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact).render(4, 2).images()["rgb"]
    ca = CachedIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact, FakeCache()).render(4, 2).images()["rgb"]
    line_ex = np.all(np.abs(ex - [0, 1, 0]) < 1e-6, axis=-1)
    line_ca = np.all(np.abs(ca - [0, 1, 0]) < 1e-6, axis=-1)
    assert line_ex.sum() > 10
    assert np.array_equal(line_ex, line_ca)


def test_the_dictionary_draws_the_nearest_line_front_to_back():
    """Two types fire at the same vertex, A (listed first, shape ids, a 1-pixel stencil) on a
    pair 5 away and B (material ids, 3 pixels) on pairs 2 away: front to back B's line wins
    wherever B fires; 'listed' takes A's everywhere."""
    from nlnrc_style.lines.layout import AuxView
    from nlnrc_style.styles import make_style
    from nlnrc_style.styles.base import Theta

    m = 4000
    f = np.zeros((m, L.WIDTH, 3))
    f[:, L.VALID] = f[:, L.HIT] = 1.0
    f[:, L.OFF, 1], f[:, L.OFF, 2] = 0.5, 2.0
    f[:, L.SHAPE] = [0, 1, 0]
    f[:, L.MAT] = [0, 0, 1]
    f[:, L.DIST] = [5.0, 5.0, 2.0]
    a = line_type(stencil={"type": "disk", "radius": 1.0}, comparisons=4,
                  appearance={"type": "constant", "colour": [1.0, 0.0, 0.0]})
    b = line_type(metric="material", stencil={"type": "disk", "radius": 3.0}, comparisons=4,
                  appearance={"type": "constant", "colour": [0.0, 0.0, 1.0]})
    u = np.random.default_rng(3).random((m, 2 * 9))
    for order in ("front_to_back", "listed"):
        style = make_style({"type": "feature_lines", "types": [a, b], "order": order, "reference_width": None},
                           "lines", "lines")
        style.configure(64, 2, 3.0)
        res = style.test(Theta(m, {"aux_frame": AuxView(f, None, 1e-3, np.zeros(1)),
                                   "depth": np.zeros(m, np.int64)}), u)
        assert res.end.all()
        blue = res.colour[:, 2] > 0.5
        if order == "listed":
            assert not blue.any()
        else:
            # B finds its line unless all 4 of its pairs are (0, 1): (1/3)^4.
            assert abs(blue.mean() - (1 - (1 / 3) ** 4)) < 0.02


def test_west_2021_baseline_draws_the_outline():
    """method west2021 (base-vs-auxiliary pairs, cone sampling of deeper edges) in the same
    framework: a narrower band than the pair search on the same outline."""
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    pairs = integrator_of(resolve(lines_cfg(scene, [line_type()]), 64, 64, 16)).render(16, 1).images()["rgb"]
    west = integrator_of(resolve(lines_cfg(scene, [line_type()], method="west2021"), 64, 64, 16)).render(
        16, 1).images()["rgb"]
    assert west[..., 0].sum() > 0.3 * pairs[..., 0].sum()
    assert west[..., 0].sum() < pairs[..., 0].sum()


def test_a_scaled_line_darkens_what_it_covers():
    """appearance: scaled multiplies the radiance leaving the vertex by its colour."""
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0], {"sky": {"type": "constant", "radiance": 1.0}})
    scene["ball"]["bsdf"] = {"type": "diffuse", "reflectance": 0.8}
    base = integrator_of(resolve({"scene": scene}, 48, 48, 8)).render(8, 1).images()["rgb"]
    cfg = lines_cfg(scene, [line_type(metric="normal", threshold=0.0, min_difference=5.0,
                                      appearance={"type": "scaled", "colour": [0.5, 0.5, 0.5]})])
    img = integrator_of(resolve(cfg, 48, 48, 8)).render(8, 1).images()["rgb"]
    assert img.sum() < 0.99 * base.sum()
    assert np.all(img <= base + 1e-9)


# -- bad configs ---------------------------------------------------------------------------------
@pytest.mark.parametrize("bad, key", [
    ({"stencil": {"type": "disk", "radius": 0}}, "radius"),
    ({"min_difference": -1}, "min_difference"),
    ({"metric": "curvature"}, "metric"),
    ({"stencil": {"type": "square"}}, "stencil"),
    ({"comparisons": 4, "blend_weight": 0.1}, "types"),
    ({"appearance": {"type": "constant", "colour": [1, -1, 0]}}, "colour"),
    ({"depths": [-1]}, "depths"),
])
def test_bad_line_configs_fail_in_one_line(bad, key):
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    with pytest.raises(ConfigError) as e:
        resolve(lines_cfg(scene, [line_type(**bad)]), 16, 16, 1)
    msg = str(e.value)
    assert "\n" not in msg and "lines" in msg and key in msg, msg


def test_a_style_named_lines_is_refused_next_to_the_dictionary():
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    cfg = lines_cfg(scene, [line_type()])
    cfg["styles"] = {"lines": {"type": "cel", "thresholds": [0.5], "levels": [0.1, 0.9]}}
    with pytest.raises(ConfigError, match="lines"):
        resolve(cfg, 16, 16, 1)


def test_batches_carry_the_wavefronts_camera_into_the_frames():
    """Every integrator route hands the frames a camera: a path batch started without one fails
    with a clear error instead of tracing from garbage."""
    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    run = resolve(lines_cfg(scene, [line_type()]), 8, 8, 1)
    it = PathTreeIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact)
    rays = it.camera_rays(np.arange(4), 1, 0)
    batch = PathBatch.start(rays, it.path_state(np.arange(4), rays[5]))
    with pytest.raises(RuntimeError, match="camera"):
        it.blocks.start(batch)


@pytest.mark.parametrize("stencil", [{"type": "disk", "radius": 2.0}, {"type": "square", "half_width": 1.5},
                                     {"type": "radial", "radius": 3.0,
                                      "profile": [[0.0, 0.0], [0.3, 0.0], [0.35, 1.0], [0.8, 1.0], [1.0, 0.0]]}])
def test_the_compiled_stencil_is_the_stencils_own_rule(stencil):
    """kernels.line_kernels.inside (what the pair search uses) equals lines.stencil's contains."""
    from nlnrc_style.lines.style import StencilConfig

    st = StencilConfig(**stencil).build(1.0)
    off = np.random.default_rng(4).uniform(-3.5, 3.5, (20000, 2))
    kind, size, prof_r, prof_w = st.table()
    got = LK.stencil_inside(off[:, 0], off[:, 1], kind, float(size), float(st.bounding_radius), prof_r, prof_w)
    assert np.array_equal(got, st.contains(off))
    assert 0.05 < got.mean() < 0.95


def test_vertex_test_uniforms_are_the_keys_streams():
    """The compiled uniform matrix a vertex test reads is rng.uniform of each dimension."""
    from nlnrc_style import rng
    from nlnrc_style.kernels.rng_kernels import uniform_matrix

    keys = rng.path_keys(3, np.arange(500), np.zeros(500, np.int64))
    u = uniform_matrix(keys, 7)
    assert np.array_equal(u, np.stack([rng.uniform(keys, j) for j in range(7)], axis=1))
    assert uniform_matrix(keys, 0).shape == (500, 0)


def test_deeper_lines_follow_reflections_not_diffuse_bounces_by_default():
    """Lines at depth 1 over a diffuse floor: none by default (``through: [glossy, delta]``), some
    when diffuse events are allowed (the outline seen by the floor's interreflection)."""
    scene = sphere_scene([0, 1.0, 6], [0, 0.0, 0], {
        "floor": {"type": "rectangle", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": -90}}, {"scale": 6}],
                  "bsdf": {"type": "diffuse", "reflectance": 0.8}}}, fov=40)
    plain = integrator_of(resolve(lines_cfg(scene, [line_type(depths=[1])]), 32, 32, 8)).render(8, 1).images()
    assert plain["rgb"].max() == 0.0
    diffuse = line_type(depths=[1], through=["diffuse", "glossy", "delta"])
    img = integrator_of(resolve(lines_cfg(scene, [diffuse]), 32, 32, 8)).render(8, 1).images()
    assert img["rgb"].max() > 0.0


def test_the_cache_gets_no_input_for_the_line_dictionary():
    """Lines are evaluated outside the network: a run with a line dictionary has the same cache
    inputs as the run without it."""
    from cache.features import FeatureSpec

    scene = sphere_scene([0, 1.5, 5], [0, 1.5, 0])
    cfg = {"scene": scene, "styles": {"cel": {"type": "cel", "thresholds": [0.5], "levels": [0.2, 0.8]}},
           "bindings": [{"shape": "ball", "style": "cel", "then": "disable"}]}
    plain = resolve(cfg, 16, 16, 1)
    lined = resolve({**cfg, **lines_cfg(scene, [line_type(depths=[0, 1])])}, 16, 16, 1)
    a = FeatureSpec.for_scene(plain.scene, plain.styleset)
    b = FeatureSpec.for_scene(lined.scene, lined.styleset)
    assert a.fields == b.fields and ("flags", 3) in a.fields


# -- frames hold what their metrics read ----------------------------------------------------------
def test_frames_hold_only_the_fields_their_metrics_and_edges_read():
    """Depth and normal lines at the camera vertex keep 11 of the 21 floats of a candidate; lines
    detected deeper add what the next edge reads, anisotropic scenes the tangent too."""
    from nlnrc_style.lines.layout import FIELDS, Layout

    top = Layout.for_lines(["depth", "normal"], continues=False, anisotropic=False)
    assert top.fields == {"valid", "hit", "off", "dist", "n", "d"} and top.WIDTH == 11
    assert top.P == top.S == top.EVENTS == -1
    assert Layout.for_lines(["shape"], False, False).WIDTH == 6
    deep = Layout.for_lines(["shape"], continues=True, anisotropic=False)
    assert {"p", "n", "d", "tri", "events"} <= deep.fields and "s" not in deep.fields
    assert "s" in Layout.for_lines(["shape"], True, True).fields
    assert Layout().WIDTH == Layout.WIDTH == sum(w for _, w in FIELDS)
    with pytest.raises(ValueError, match="unknown frame fields"):
        Layout({"colour"})


@pytest.mark.parametrize("depths", [[0], [0, 1]])
def test_trimmed_frames_draw_the_same_lines_as_full_ones(monkeypatch, depths):
    """The lines dictionary (five metrics, shape-, radiance- and shadow-based among them) gives the
    same image, bit for bit, whether its frames hold every field or only the ones it reads."""
    from nlnrc_style.lines import layout

    cfg = yaml.safe_load(open(os.path.join(os.path.dirname(HERE), "configs", "lines-dictionary.yaml")))
    cfg["lines"]["types"].append(line_type(metric="shadow", stencil={"type": "disk", "radius": 2.0}))
    for t in cfg["lines"]["types"]:
        t["depths"] = depths
        t["through"] = ["diffuse", "glossy", "delta"]
    cfg["scene"] = os.path.join(os.path.dirname(HERE), "nlnrc_style", "builtin_configs", "cornell-box.yaml")
    cfg.pop("render", None)

    def image():
        it = integrator_of(resolve(cfg, 48, 48, 2))
        return it.render(2, 5).images()["rgb"], it.blocks.spec.layout.WIDTH

    trimmed, w_trim = image()
    monkeypatch.setattr(layout.Layout, "for_lines", classmethod(lambda cls, *a: cls()))
    full, w_full = image()
    assert w_full == layout.Layout.WIDTH and w_trim < w_full
    assert np.array_equal(trimmed, full)


# -- shadow lines: the light connection extends the auxiliary paths ------------------------------------
def shadow_scene(types):
    """A point light, a sphere above and outside the view, its shadow on a dim floor seen from
    above: light (2, 4, 0), sphere (1, 2, 0) r 0.4 (its shadow falls around the origin)."""
    scene = {"type": "scene", "integrator": {"type": "path", "max_depth": 3},
             "sensor": {"type": "perspective", "fov": 60,
                        "to_world": {"lookat": {"origin": [0, 2.0, 0], "target": [0, 0, 0], "up": [0, 0, -1]}},
                        "film": {"type": "hdrfilm", "width": 96, "height": 96}},
             "floor": {"type": "rectangle", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": -90}}, {"scale": 5}],
                       "bsdf": {"type": "diffuse", "reflectance": 0.1}},
             "ball": {"type": "sphere", "center": [1.0, 2.0, 0.0], "radius": 0.4, "bsdf": BLACK},
             "sun": {"type": "point", "position": [2.0, 4.0, 0.0], "intensity": 20.0}}
    return {"scene": scene, "lines": {"types": types, "reference_width": None, "n_aux": 16}}


def shadow_distance(sc, light, centre, radius):
    """Signed distance in pixels of each pixel centre's floor point (y = 0) to the edge of the
    sphere's shadow (positive where lit), from the light-ray-to-centre distance and its image
    gradient."""
    from nlnrc_style import rng
    from nlnrc_style.integrators.stats import RenderStats

    w, h = sc.width, sc.height
    pix = np.arange(w * h)
    cam = offset_camera(sc, pix, 1, 0, RenderStats())
    key = cam(pix, np.zeros((w * h, 2)))[5]
    centre_off = (np.stack([pix % w, pix // w], axis=1) + 0.5
                  - sc.camera.film_points(pix, rng.uniform(key, 0), rng.uniform(key, 1)))
    light, centre = np.asarray(light, float), np.asarray(centre, float)

    def dist(off):
        o, d = cam(pix, centre_off + off)[:2]
        x = o - (o[:, 1] / d[:, 1])[:, None] * d  # the floor point
        u = x - light
        u /= np.linalg.norm(u, axis=1, keepdims=True)
        oc = centre - light
        return np.linalg.norm(oc - (u @ oc)[:, None] * u, axis=1) - radius

    e = 1e-3
    g = np.hypot((dist(np.array([e, 0])) - dist(np.array([-e, 0]))) / (2 * e),
                 (dist(np.array([0, e])) - dist(np.array([0, -e]))) / (2 * e))
    return (dist(np.zeros(2)) / np.maximum(g, 1e-12)).reshape(h, w)


def test_a_shadow_line_follows_the_edge_of_a_cast_shadow():
    """White shadow lines (a lit and an unlit candidate on the base's light connection) lie in
    the band around the analytic edge of the sphere's shadow on the floor (IoU >= 0.8), on both
    sides of it; the floor elsewhere stays dark, and a shadow-less outline type draws nothing
    there."""
    white = {"type": "constant", "colour": [1.0, 1.0, 1.0]}
    run = resolve(shadow_scene([line_type(metric="shadow", appearance=white)]), 96, 96, 32)
    it = integrator_of(run)
    img = it.render(32, 1).images()["rgb"][..., 0]
    assert it.blocks.spec.layout.LIT >= 0
    sd = shadow_distance(run.scene, [2.0, 4.0, 0.0], [1.0, 2.0, 0.0], 0.4)
    assert (sd < -3).sum() > 300, "the shadow is not in view"
    want = np.abs(sd) < band_half_width(3.0, 16)
    got = img > 0.5
    assert iou(got, want) >= 0.8, iou(got, want)
    assert got[sd > 1].sum() > 30 and got[sd < -1].sum() > 30
    assert img[np.abs(sd) > 5].max() < 0.2
    # The same scene with a depth type only: the floor is one surface, no line anywhere.
    run = resolve(shadow_scene([line_type(metric="depth", appearance=white)]), 96, 96, 4)
    assert integrator_of(run).render(4, 1).images()["rgb"].max() < 0.2


def test_shadow_lines_are_the_same_in_plain_exact_and_cached_renders():
    """Shadow lines are vertex tests like every line type: the plain and exact renders of a run
    give the same image, and the cached render draws the same line pixels."""
    colour = [0.0, 1.0, 0.0]
    cfg = shadow_scene([line_type(metric="shadow", appearance={"type": "constant", "colour": colour})])
    a = integrator_of(resolve(cfg, 32, 32, 2, mode="plain")).render(2, 4).images()["rgb"]
    run = resolve(cfg, 32, 32, 2, mode="exact")
    b = integrator_of(run).render(2, 4).images()["rgb"]
    assert np.array_equal(a, b)
    ca = CachedIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact, FakeCache()).render(2, 4).images()["rgb"]
    line_b = np.all(np.abs(b - colour) < 1e-6, axis=-1)
    assert line_b.sum() > 5
    assert np.array_equal(line_b, np.all(np.abs(ca - colour) < 1e-6, axis=-1))


def test_wavefronts_on_the_worker_threads_give_the_one_thread_image():
    """With auxiliary frames, whole wavefronts go to the worker threads (integrators.wavefronts):
    the image, bit for bit, and the ray counts are those of one wavefront at a time."""
    from nlnrc_style.integrators.base import Integrator
    from nlnrc_style.integrators.stats import RenderStats

    cfg = yaml.safe_load(open(os.path.join(os.path.dirname(HERE), "configs", "lines-dictionary.yaml")))
    cfg["scene"] = os.path.join(os.path.dirname(HERE), "nlnrc_style", "builtin_configs", "cornell-box.yaml")
    cfg.pop("render", None)
    cfg["lines"]["types"].append(line_type(metric="shadow", depths=[0, 1]))
    run = resolve(cfg, 40, 40, 8)
    it = integrator_of(run)
    it.batch_size = 2048  # 7 wavefronts
    assert it.workers.n > 1
    threaded = it.render(8, 3, stats=RenderStats())
    st_t = dict(it.stats.rays)
    one = integrator_of(run)
    one.batch_size = 2048
    one._fill = Integrator._fill.__get__(one)
    single = one.render(8, 3, stats=RenderStats())
    assert it.__dict__.get("_wave_pool") is not None and one.__dict__.get("_wave_pool") is None
    for k in ("rgb", "normal", "shape_id"):
        assert np.array_equal(threaded.images()[k], single.images()[k]), k
    assert st_t == dict(one.stats.rays) and st_t["aux"] > 0
