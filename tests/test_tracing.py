import numpy as np
from conftest import cornell

from nlnrc_style.tracing import EmbreeTracer, NumpyTracer, spawn_origin


def random_rays(rng, n, lo=-0.95, hi=0.95):
    o = rng.uniform(lo, hi, (n, 3))
    d = rng.normal(size=(n, 3))
    return o, d / np.linalg.norm(d, axis=1, keepdims=True)


def test_raw_hits_map_to_the_same_triangles_as_intersect(cornell_dict, rng):
    s = cornell(cornell_dict)
    o, d = random_rays(rng, 2000)
    o32, d32 = o.astype(np.float32), d.astype(np.float32)
    for tr in (EmbreeTracer(s), NumpyTracer(s)):
        h, r = tr.intersect(o32, d32), tr.intersect_raw(o32, d32)
        hit = r.geom >= 0
        assert np.array_equal(hit, h.tri >= 0) and r.geom.dtype == np.int32 and r.u.dtype == np.float32
        assert np.array_equal(tr.tri_offset[r.geom[hit]] + r.prim[hit], h.tri[hit])
        assert np.array_equal(s.tri_shape[h.tri[hit]], r.geom[hit])
        assert np.allclose(r.t[hit], h.t[hit], rtol=1e-6) and np.allclose(r.u[hit], h.u[hit], atol=1e-6)
        assert np.all(np.isinf(r.t[~hit]))
        far = np.full(len(o), 0.5, np.float32)
        short = tr.intersect_raw(o32, d32, far)
        assert np.all(short.t[short.geom >= 0] <= 0.5) and np.array_equal(far, np.full(len(o), 0.5, np.float32))


def test_embree_and_numpy_agree_on_closest_hits(cornell_dict, rng):
    s = cornell(cornell_dict)
    e, n = EmbreeTracer(s), NumpyTracer(s)
    o, d = random_rays(rng, 3000)
    a, b = e.intersect(o, d), n.intersect(o, d)
    assert np.array_equal(a.tri >= 0, b.tri >= 0)
    hit = a.tri >= 0
    assert hit.mean() > 0.7  # the box is open at the front
    # The same point; the shape may differ only where surfaces coincide (the boxes stand on the
    # floor: their bottom faces are coplanar with it), and triangle ids on a quad's diagonal.
    pa = o[hit] + a.t[hit, None] * d[hit]
    assert np.max(np.abs(a.t[hit] - b.t[hit]) / np.maximum(b.t[hit], 1e-3)) < 1e-4
    differ = s.tri_shape[a.tri[hit]] != s.tri_shape[b.tri[hit]]
    assert differ.mean() < 0.005
    assert np.allclose(pa[differ, 1], -1.0, atol=1e-4)  # all on the floor plane
    # The barycentrics reproduce the hit point.
    P = s.tri_p[a.tri[hit]]
    q = (1 - a.u[hit] - a.v[hit])[:, None] * P[:, 0] + a.u[hit, None] * P[:, 1] + a.v[hit, None] * P[:, 2]
    assert np.max(np.linalg.norm(q - pa, axis=1)) < 1e-5


def test_embree_and_numpy_agree_on_occlusion(cornell_dict, rng):
    s = cornell(cornell_dict)
    e, n = EmbreeTracer(s), NumpyTracer(s)
    o, d = random_rays(rng, 3000)
    tmax = rng.uniform(0.01, 2.0, len(o))
    a, b = e.occluded(o, d, tmax), n.occluded(o, d, tmax)
    truth = n.intersect(o, d).t
    clear = np.abs(truth - tmax) > 1e-4  # away from the decision boundary
    assert np.array_equal(a[clear], b[clear])
    assert 0.1 < a.mean() < 0.9
    assert tmax.min() > 0  # tmax is not modified


def test_results_do_not_depend_on_thread_count(cornell_dict, rng):
    s = cornell(cornell_dict)
    o, d = random_rays(rng, 200000)
    a, b = EmbreeTracer(s, threads=1).intersect(o, d), EmbreeTracer(s, threads=2).intersect(o, d)
    assert np.array_equal(a.tri, b.tri) and np.array_equal(a.t, b.t)


def test_spawned_rays_do_not_hit_their_own_surface(cornell_dict, rng):
    """Rays leaving a wall (either side) must not re-hit it, for scenes scaled 1e-3 to 1e4 and moved."""
    base = cornell(cornell_dict)
    for scale, shift in ((1e-3, 0.0), (1.0, 0.0), (1e4, 0.0), (1.0, 1e3)):
        d = {**cornell_dict, "floor": {**cornell_dict["floor"], "to_world": [
            {"translate": [shift, shift - scale, shift]}, {"scale": scale},
            {"rotate": {"axis": [1, 0, 0], "angle": -90}}]}}
        s = cornell(d)
        fl = next(sh for sh in s.shapes if sh.name == "floor")
        tr = EmbreeTracer(s)
        n = 20000
        tri = fl.tri_start + rng.integers(0, fl.tri_count, n)
        b = rng.uniform(0, 1, (n, 2))
        b = np.where(b.sum(1, keepdims=True) > 1, 1 - b, b)
        P = s.tri_p[tri]
        p = (1 - b[:, 0:1] - b[:, 1:2]) * P[:, 0] + b[:, 0:1] * P[:, 1] + b[:, 1:2] * P[:, 2]
        ng = s.tri_ng[tri]
        w = rng.normal(size=(n, 3))
        w /= np.linalg.norm(w, axis=1, keepdims=True)
        # Include grazing directions: 1e-3 rad above/below the plane.
        w[: n // 4] -= ng[: n // 4] * np.sum(w[: n // 4] * ng[: n // 4], axis=1, keepdims=True)
        w[: n // 4] += 1e-3 * ng[: n // 4] * np.sign(rng.normal(size=(n // 4, 1)))
        w /= np.linalg.norm(w, axis=1, keepdims=True)
        o = spawn_origin(p, ng, w, s.extent)
        h = tr.intersect(o, w)
        self_hits = np.isin(h.tri, np.arange(fl.tri_start, fl.tri_start + fl.tri_count))
        assert self_hits.sum() == 0, (scale, shift, self_hits.sum())
    assert base.extent > 0
