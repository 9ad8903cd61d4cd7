"""The path engine (issue 11): per-path blocks on every route, exported BSDF events, the camera's
image-space offset."""

from collections import Counter

import numpy as np
import pytest
from golden import GLASS_STYLED, FakeCache, _cfg, _prepare

from nlnrc_style.integrators import CachedIntegrator, NRCSampler, PathTracer
from nlnrc_style.integrators.base import camera_rays
from nlnrc_style.integrators.batch import Blocks, BlockSpec, PathBatch, PathState
from nlnrc_style.integrators.engine import VertexStep
from nlnrc_style.integrators.stats import RenderStats
from nlnrc_style.kernels import bsdf_kernels as B
from nlnrc_style.render import integrator_of


class RootBlock(BlockSpec):
    """Test block: each node holds (tree root, depth); every observation walks every live path's
    chain back to its camera node and checks it."""

    width = 2

    def __init__(self):
        self.seen = Counter()
        self.vertex_rows = 0
        self.started = 0

    def initial(self, batch):
        self.started += len(batch)
        return np.stack([batch.root, np.zeros(len(batch))], axis=1).astype(float)

    def at_vertex(self, batch, rows, vertices):
        self.vertex_rows += len(rows)
        return np.stack([batch.root[rows], np.full(len(rows), batch.depth)], axis=1).astype(float)

    def observe(self, pool, route, ref, root, depth):
        self.seen[route] += len(ref)
        r = ref.copy()
        assert np.all(r >= 0), f"{route}: a live path lost its block"
        for _ in range(depth + 3):
            i = np.nonzero(r >= 0)[0]
            if not len(i):
                break
            assert np.array_equal(pool.data[r[i], 0], root[i]), f"{route}: a block of another path"
            assert np.all(pool.depth[r[i]] <= depth), f"{route}: a node deeper than the path"
            last = r[i]
            r[i] = pool.parent[r[i]]
        else:
            pytest.fail(f"{route}: a chain longer than the path")
        # Every chain ends at a camera node (depth 0, data depth 0).
        assert np.all(pool.data[last, 1] == 0) and np.all(pool.depth[last] == 0)


def with_block(integ):
    spec = RootBlock()
    integ.blocks = Blocks(spec)
    return integ, spec


def test_a_block_rides_through_every_integrator_and_route_intact():
    spec_routes = Counter()
    # Path tree, streamed plain children (cel at the first vertex, then disabled).
    it, spec = with_block(integrator_of(_prepare(_cfg("cel-compare.yaml"), {"exact.inner_samples": [4]})))
    it.render(2, 3)
    spec_routes.update(spec.seen)
    assert spec.seen["plain_children"] > 0 and spec.seen["plain"] > 0 and spec.seen["general"] > 0
    # Path tree, general route at every depth (styled glass ball and walls).
    it, spec = with_block(integrator_of(_prepare(GLASS_STYLED)))
    it.fuse_plain_children = False
    it.render(2, 3)
    spec_routes.update(spec.seen)
    assert spec.seen["general"] > spec.started
    # Cached render: delta chains through the glass ball, gathers at rough vertices.
    run = _prepare(GLASS_STYLED)
    ci, spec = with_block(CachedIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact, FakeCache(), 3))
    ci.render(2, 3)
    spec_routes.update(spec.seen)
    assert spec.seen["chain"] > spec.started and spec.seen["gather"] > 0
    # Training paths.
    s, spec = with_block(NRCSampler(run.scene, run.tracer, run.styleset, run.cfg.exact))
    s.training_paths(256, 0, 0)
    spec_routes.update(spec.seen)
    # The base tracer (plain parts only).
    pt, spec = with_block(PathTracer(run.scene, run.tracer))
    pt.render(2, 3)
    spec_routes.update(spec.seen)
    assert spec.started == run.scene.width * run.scene.height * 2
    assert set(spec_routes) == {"general", "plain", "plain_children", "chain", "gather", "train"}


def test_children_share_their_parents_prefix():
    """N = 8 children of each camera vertex reference that vertex's node: one node per vertex
    traced, none copied, and up to 8 first child nodes per parent."""
    run = _prepare(GLASS_STYLED, {"exact.inner_samples": [8, 1]})
    it, spec = with_block(integrator_of(run))
    it.fuse_plain_children = False
    it.render(1, 5)
    pool = it.blocks.pool
    assert len(pool) == spec.started + spec.vertex_rows
    n = len(pool)
    parent, depth = pool.parent[:n], pool.depth[:n]
    first_child = np.nonzero((depth == 1) & (parent >= 0) & (depth[np.maximum(parent, 0)] == 0))[0]
    par = parent[first_child]
    vertex_parents = par[pool.parent[par] >= 0]  # parents that are vertex nodes, not camera nodes
    counts = np.bincount(vertex_parents)
    assert counts.max() == 8 and len(np.unique(vertex_parents)) > 10


def _one_bounce(config):
    run = _prepare(config)
    it = integrator_of(run)
    sc = it.scene
    n = sc.width * sc.height
    flat = np.arange(n * 16)
    rays = camera_rays(sc, flat, 16, 11, RenderStats())
    batch = PathBatch.start(rays, PathState())
    step = VertexStep(it)
    v = step.arrive(batch, True)
    nxt = step.scatter(batch, v, v.mat, batch.beta, False)
    src = nxt.slot
    fr = v.frame[src]
    wi = np.einsum("nij,nj->ni", fr, nxt.d)
    return sc, v.mat[src], v.wo_l[src], wi, nxt


def test_bsdf_samples_export_their_lobe_and_half_vector():
    from nlnrc_style.frames import half_vector

    sc, mat, wo, wi, nxt = _one_bounce(_cfg("glass.yaml"))
    code = sc.mat_code[mat]
    lobe = nxt.lobe
    refl = wi[:, 2] * wo[:, 2] > 0
    assert np.all(lobe[code == B.DIFFUSE] == B.LOBE_DIFFUSE)
    d = code == B.DIELECTRIC
    assert d.sum() > 20 and np.all(nxt.prev_delta[d])
    assert np.array_equal(lobe[d], np.where(refl[d], B.LOBE_DELTA_R, B.LOBE_DELTA_T))
    assert np.any(lobe[d] == B.LOBE_DELTA_T) and np.any(lobe[d] == B.LOBE_DELTA_R)
    # A smooth interface's half-vector is its normal, for reflection and refraction alike:
    # this holds only with the right relative IOR of the event.
    h = half_vector(wo[d], wi[d], nxt.event_eta[d], lobe[d])
    assert np.allclose(h, [0.0, 0.0, 1.0], atol=1e-6)
    r = code == B.ROUGHDIELECTRIC
    assert r.sum() > 20 and not np.any(nxt.prev_delta[r])
    assert np.array_equal(lobe[r], np.where(refl[r], B.LOBE_GLOSSY_R, B.LOBE_GLOSSY_T))
    h = half_vector(wo[r], wi[r], nxt.event_eta[r], lobe[r])
    t = lobe[r] == B.LOBE_GLOSSY_T
    # Through a microfacet wo and wi lie on opposite sides of it (on one side for reflection),
    # and Snell's law holds about it with the event's IOR (sin_o = eta sin_i).
    cos_o, cos_i = np.sum(wo[r] * h, 1), np.sum(wi[r] * h, 1)
    assert np.any(t) and np.any(~t)
    assert np.all(cos_o[t] * cos_i[t] < 0) and np.all(cos_o[~t] * cos_i[~t] > 0)
    sin_o, sin_i = np.sqrt(1 - cos_o[t] ** 2), np.sqrt(1 - cos_i[t] ** 2)
    assert np.allclose(sin_o, nxt.event_eta[r][t] * sin_i, atol=1e-6)


def test_roughplastic_reports_which_of_its_lobes_it_sampled():
    sc, mat, wo, wi, nxt = _one_bounce(_cfg("glossy.yaml"))
    rp = sc.mat_code[mat] == B.ROUGHPLASTIC
    if not rp.any():
        pytest.skip("no roughplastic in glossy.yaml")
    lobes = set(np.unique(nxt.lobe[rp]).tolist())
    assert lobes == {B.LOBE_DIFFUSE, B.LOBE_GLOSSY_R}
    # Specular-lobe samples are mirror-like about a microfacet near the normal; diffuse ones are
    # spread over the hemisphere: their directions differ in how close wi is to reflect(wo).
    mirror = np.stack([-wo[:, 0], -wo[:, 1], wo[:, 2]], axis=1)
    close = np.sum(wi * mirror, 1)
    assert close[rp & (nxt.lobe == B.LOBE_GLOSSY_R)].mean() > close[rp & (nxt.lobe == B.LOBE_DIFFUSE)].mean() + 0.2


@pytest.mark.parametrize("config", ["cornell-box", "dof.yaml"])
def test_camera_offset_moves_the_film_point_and_keeps_the_lens_sample(config):
    from nlnrc_style import rng

    run = _prepare(config if config == "cornell-box" else _cfg(config))
    sc = run.scene
    cam = sc.camera
    spp = 4
    flat = np.arange(0, sc.width * sc.height * spp, 7)
    st = RenderStats()
    base = camera_rays(sc, flat, spp, 5, st)
    same = camera_rays(sc, flat, spp, 5, st, offset=np.zeros((len(flat), 2)))
    for a, b in zip(base, same, strict=True):
        assert np.array_equal(a, b)
    off = np.random.default_rng(0).uniform(-3, 3, (len(flat), 2))
    o, d, _, _, _, key = camera_rays(sc, flat, spp, 5, st, offset=off)
    assert np.array_equal(key, base[5])
    pix = flat // spp
    s = cam.film_points(pix, rng.uniform(key, 0), rng.uniform(key, 1)) + off
    fx, fy = s[:, 0] / sc.width, s[:, 1] / sc.height
    lens = np.stack([rng.uniform(key, 2), rng.uniform(key, 3)], axis=1)
    o_ref, d_ref, _ = cam.generate_rays(fx, fy, lens)
    assert np.allclose(d, d_ref, atol=1e-9) and np.allclose(o, o_ref, atol=1e-9)
    if cam.aperture_radius > 0:
        # The same lens point: the rays with and without the offset leave the lens together.
        lens_o = o - d * (cam.near_clip / (d @ cam.forward))[:, None]
        lens_b = base[0] - base[1] * (cam.near_clip / (base[1] @ cam.forward))[:, None]
        assert np.allclose(lens_o, lens_b, atol=1e-9)



@pytest.mark.parametrize("config", ["glass", "cel-compare"])
def test_the_pipelined_wavefront_gives_the_image_of_the_plain_one(config, monkeypatch):
    """With several workers the path tree traces a wavefront as a pipeline of chunks (the
    children of one chunk on the workers while the main thread runs the next chunk's camera
    vertex). Same samples, same counters and rays; the radiance to rounding (a chunk may take
    the fused route where the whole wavefront took the general one)."""
    from nlnrc_style.integrators import path_tree
    from nlnrc_style.integrators.base import Workers

    run = _prepare(GLASS_STYLED if config == "glass" else _cfg("cel-compare.yaml"), {"exact.inner_samples": [3, 2]})
    one = integrator_of(run)
    one.workers = Workers(1)
    st1 = RenderStats()
    a = one.render(4, 9, stats=st1)
    monkeypatch.setattr(path_tree, "PIPE_CHUNK", 96)
    two = integrator_of(run)
    assert two.workers.n == 2
    st2 = RenderStats()
    b = two.render(4, 9, stats=st2)
    assert np.count_nonzero(a.rgb) > 0.5 * a.rgb.size
    assert np.allclose(a.rgb, b.rgb, rtol=1e-9, atol=1e-12) and np.array_equal(a.shape_id, b.shape_id)
    for k in ("tree_nodes", "style_evals"):
        assert np.array_equal(a.extra[k], b.extra[k]), k
    assert dict(st1.rays) == dict(st2.rays) and st1.vertices == st2.vertices


def test_light_sampling_reports_its_light_points():
    run = _prepare("cornell-box")
    it = integrator_of(run)
    sc = it.scene
    rays = camera_rays(sc, np.arange(sc.width * sc.height), 1, 3, RenderStats())
    batch = PathBatch.start(rays, PathState())
    step = VertexStep(it)
    v = step.arrive(batch, True)
    sink = np.zeros((len(batch), 3))
    rows, tri, y, unblocked = step.light(batch, v, v.mat, batch.beta, sink, batch.slot)
    light = next(i for i, s in enumerate(sc.shapes) if s.emitter >= 0)
    assert len(rows) > 0.5 * len(batch) and np.all(sc.tri_shape[tri] == light)
    # The points lie on the light's triangles, and only unblocked samples added radiance.
    lo, hi = sc.tri_p[tri].min(axis=1), sc.tri_p[tri].max(axis=1)
    assert np.all((y >= lo - 1e-9) & (y <= hi + 1e-9))
    assert np.all(sink[rows[~unblocked]] == 0) and np.all(sink[rows[unblocked]].sum(axis=1) > 0)
