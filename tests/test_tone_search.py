"""The anchor search of image-space tone is exact: the kd-ordered trees and the best-first walk
return the same candidates as a brute-force scan, for every distance and awkward anchor sets."""

from __future__ import annotations

import numpy as np
import pytest

from nlnrc_style.kernels import tone_kernels as TK
from nlnrc_style.tone.anchors import _assemble
from nlnrc_style.tone.params import ToneConfig


def _anchor_sets(rng):
    """Four prefix nodes: a uniform patch, a thin curve (stretched), clustered duplicates, and
    a node of three anchors (fewer than the candidates)."""
    n1 = 3000
    a = np.c_[rng.uniform(-1, 1, n1), rng.uniform(-1, 1, n1), rng.normal(0, 0.01, n1)]
    t = rng.uniform(0, 6, 1500)
    b = np.c_[np.cos(t) * 2, np.sin(t) * 2, 0.002 * rng.normal(size=1500)] + [0, 0, 3]
    c = np.repeat(rng.normal(size=(40, 3)) * 0.3, 20, axis=0) + [3, 0, 0]
    d = rng.normal(size=(3, 3)) + [0, 3, 0]
    out, row = [], 0
    for node, p in enumerate((a, b, c, d), start=1):
        s = rng.uniform(0, 320, (len(p), 2))
        prev = p + rng.normal(size=p.shape) + [0, 0, 4]
        # the depth column carries a row id here, to follow each anchor through the reordering
        out.append((p, prev, s, np.full(len(p), node), np.arange(row, row + len(p))))
        row += len(p)
    return out


@pytest.fixture(scope="module")
def cache():
    rng = np.random.default_rng(7)
    recs = _anchor_sets(rng)
    pos, prev, s, node, row = (np.concatenate(c) for c in zip(*recs, strict=True))
    child = np.full((5, 1), -1, np.int64)
    # prefix nodes of depth 1 (depth-0 nodes are not searched when closed forms are on: see below)
    a = _assemble(pos, prev, s, node, row, child, np.array([-1, 1, 1, 1, 1]), ToneConfig(leaf_size=8), 320, 240,
                  0.0, 0)
    return a, recs


def test_depth_zero_nodes_get_one_leaf_only_when_closed_forms_invert_them():
    """Vertices seen from the camera invert in closed form, so the prepass builds no kd tree for
    the prefix nodes of depth 0 then; without closed forms they are searched and get full trees,
    and either way a search over them returns the brute-force nearest."""
    rng = np.random.default_rng(3)
    recs = _anchor_sets(rng)
    pos, prev, s, node, row = (np.concatenate(c) for c in zip(*recs, strict=True))
    child = np.full((5, 1), -1, np.int64)
    depth = np.array([-1, 0, 0, 1, 1])
    on = _assemble(pos, prev, s, node, row, child, depth, ToneConfig(leaf_size=8), 320, 240, 0.0, 0)
    off = _assemble(pos, prev, s, node, row, child, depth, ToneConfig(leaf_size=8, closed_form=False), 320, 240,
                    0.0, 0)
    assert on.tree_leaves[1] == on.tree_leaves[2] == 1
    assert off.tree_leaves[1] > 1 and off.tree_leaves[2] > 1
    np.testing.assert_array_equal(on.tree_leaves[3:], off.tree_leaves[3:])
    m, k, r_px = 200, 12, 90.0
    q_node = rng.integers(1, 3, m).astype(np.int64)
    x = np.where(q_node[:, None] == 1, 0.0, 1.0) * [0, 0, 3] + rng.normal(size=(m, 3)) * [1.5, 1.5, 0.2]
    xp = x + rng.normal(size=(m, 3)) + [0, 0, 4]
    s0 = rng.uniform(0, 320, (m, 2))
    for a in (on, off):
        idx = np.zeros((m, k), np.int64)
        cnt = np.zeros(m, np.int64)
        TK.select_candidates(q_node, x, xp, xp, s0, r_px, k, TK.ANGULAR, a.pos, a.prev, a.s, a.node_start,
                             a.node_count, a.tree_base, a.tree_leaves, a.tree, idx, cnt)
        for q in range(m):
            want, key, rows = _brute(a, q_node[q], x[q], xp[q], xp[q], s0[q], r_px, k, TK.ANGULAR)
            lookup = dict(zip(rows.tolist(), key.tolist(), strict=True))
            assert cnt[q] == len(want)
            np.testing.assert_allclose([lookup[i] for i in idx[q, :cnt[q]]], want, rtol=1e-9, atol=1e-12)


def _brute(a, node, x, xp, nrm, s0, r_px, k, metric):
    lo, hi = a.node_start[node], a.node_start[node] + a.node_count[node]
    rows = np.arange(lo, hi)
    rows = rows[np.sum((a.s[rows] - s0) ** 2, axis=1) <= r_px * r_px]
    if metric == TK.ANGULAR:
        u = (x - xp) / np.linalg.norm(x - xp)
        v = a.pos[rows] - xp
        key = 1.0 - np.clip(v @ u / np.linalg.norm(v, axis=1), -1, 1)
        return np.sort(key)[:k], key, rows
    k3 = min(4 * k, 256)
    e = np.linalg.norm(a.pos[rows] - x, axis=1)
    order = np.argsort(e, kind="stable")
    if len(rows) > k3 and e[order[k3 - 1]] == e[order[k3]]:
        return None  # duplicated anchors tie at the cut: which of them ranks is arbitrary
    near = rows[order[:k3]]
    w = a.pos[near] - a.prev[near]
    if metric == TK.MINIMUM:
        key = np.linalg.norm(np.cross(x - a.prev[near], w), axis=1) / np.linalg.norm(w, axis=1)
    else:
        tt = ((x - a.prev[near]) @ nrm) / (w @ nrm)
        key = np.linalg.norm(a.prev[near] + tt[:, None] * w - x, axis=1)
    return np.sort(key)[:k], key, near


def test_kd_order_keeps_every_anchor_in_its_node_and_spheres_bound_their_anchors(cache):
    a, recs = cache
    for node, r in enumerate(recs, start=1):
        lo, n = a.node_start[node], a.node_count[node]
        got = a.pos[lo:lo + n]
        assert n == len(r[0])
        np.testing.assert_array_equal(np.sort(got, axis=0), np.sort(r[0], axis=0))
        # every anchor keeps its own position, previous vertex and s
        j = a.depth[lo:lo + n] - r[4][0]
        np.testing.assert_array_equal(a.pos[lo:lo + n], r[0][j])
        np.testing.assert_array_equal(a.prev[lo:lo + n], r[1][j])
        np.testing.assert_array_equal(a.s[lo:lo + n], r[2][j])
        L, b = a.tree_leaves[node], a.tree_base[node]
        for j in range(L):
            h = b + L + j
            st, en = lo + j * n // L, lo + (j + 1) * n // L
            d = np.linalg.norm(a.pos[st:en] - a.tree[h, :3], axis=1)
            assert np.all(d <= a.tree[h, 3] * (1 + 1e-12) + 1e-15)
            # and the leaf's image box holds its anchors' s
            assert np.all(a.s[st:en] >= a.tree[h, 4:6]) and np.all(a.s[st:en] <= a.tree[h, 6:8])
    # one node per 64-byte cache line
    assert a.tree.ctypes.data % 64 == 0 and a.tree.strides == (64, 8)
    # kd order: the two halves under the root of the uniform patch are split along x (its longest axis)
    lo, n = a.node_start[1], a.node_count[1]
    half = lo + (a.tree_leaves[1] // 2) * n // a.tree_leaves[1]
    assert a.pos[lo:half, 0].max() <= a.pos[half:lo + n, 0].min()


def _queries(rng, node):
    """Queries (x, xp, nrm (m, 3), s0 (m, 2)) near the anchor sets of prefix nodes ``node`` (m,)
    (nodes outside 1..4 get queries about the origin)."""
    m = len(node)
    centres = np.array([[0, 0, 0], [0, 0, 0], [0, 0, 3], [3, 0, 0], [0, 3, 0]], float)
    centre = centres[np.where((node >= 1) & (node <= 4), node, 0)]
    x = centre + rng.normal(size=(m, 3)) * np.array([1.5, 1.5, 0.2])
    xp = x + rng.normal(size=(m, 3)) + [0, 0, 4]
    nrm = rng.normal(size=(m, 3))
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    s0 = rng.uniform(0, 320, (m, 2))
    return x, xp, nrm, s0


@pytest.mark.parametrize("metric", [TK.ANGULAR, TK.MINIMUM, TK.PLANE])
def test_search_returns_the_brute_force_nearest(cache, metric):
    a, _ = cache
    rng = np.random.default_rng(metric)
    m, k, r_px = 400, 12, 90.0
    node = rng.integers(1, 5, m).astype(np.int64)
    x, xp, nrm, s0 = _queries(rng, node)
    idx = np.zeros((m, k), np.int64)
    cnt = np.zeros(m, np.int64)
    TK.select_candidates(node, x, xp, nrm, s0, r_px, k, metric, a.pos, a.prev, a.s, a.node_start, a.node_count,
                         a.tree_base, a.tree_leaves, a.tree, idx, cnt)
    assert (cnt == k).mean() > 0.5 and ((cnt > 0) & (cnt < k)).any()
    checked = 0
    for q in range(m):
        ref = _brute(a, node[q], x[q], xp[q], nrm[q], s0[q], r_px, k, metric)
        if ref is None:
            continue
        want, key, rows = ref
        checked += 1
        assert cnt[q] == len(want)
        got = idx[q, :cnt[q]]
        lookup = dict(zip(rows.tolist(), key.tolist(), strict=True))
        np.testing.assert_allclose([lookup[i] for i in got], want, rtol=1e-9, atol=1e-12)
    assert checked > 0.6 * m


def test_queries_with_no_node_or_an_empty_node_find_nothing(cache):
    a, _ = cache
    node = np.array([-1, 0, 99], np.int64)
    x = np.zeros((3, 3))
    xp = np.ones((3, 3))
    idx = np.zeros((3, 4), np.int64)
    cnt = np.full(3, 7, np.int64)
    TK.select_candidates(node, x, xp, xp, np.zeros((3, 2)), 50.0, 4, TK.ANGULAR, a.pos, a.prev, a.s, a.node_start,
                         a.node_count, a.tree_base, a.tree_leaves, a.tree, idx, cnt)
    assert cnt.tolist() == [0, 0, 0]


@pytest.mark.parametrize("metric", [TK.ANGULAR, TK.MINIMUM, TK.PLANE])
def test_the_fused_search_and_fit_equals_search_then_fit(cache, metric):
    """tone_invert.invert_batch (what Lifter.lift calls) gives bit for bit what select_candidates
    followed by fit_batch give, for every fit method; rows without candidates keep their pixel."""
    from nlnrc_style.kernels import tone_fit as TF
    from nlnrc_style.kernels import tone_invert as TI

    a, _ = cache
    rng = np.random.default_rng(10 + metric)
    m, k, r_px = 300, 12, 60.0
    node = rng.integers(0, 6, m).astype(np.int64) - 1  # -1 and 5: no such node
    x, xp, nrm, s0 = _queries(rng, node)
    idx = np.zeros((m, k), np.int64)
    cnt = np.zeros(m, np.int64)
    tree = (a.pos, a.prev, a.s, a.node_start, a.node_count, a.tree_base, a.tree_leaves, a.tree)
    TK.select_candidates(node, x, xp, nrm, s0, r_px, k, metric, *tree, idx, cnt)
    fit = np.nonzero(cnt > 0)[0]
    assert 0 < len(fit) < m
    for method in range(TF.NEAREST + 1):
        sf, uf, ef = TF.fit_batch(a.pos[idx[fit]], a.s[idx[fit]], cnt[fit], x[fit], nrm[fit], method)
        s_out, used, ext = s0.copy(), np.zeros(m, np.int8), np.ones(m, bool)
        TI.invert_batch(node, x, xp, nrm, s0, r_px, k, metric, method, *tree, s_out, used, ext)
        np.testing.assert_array_equal(s_out[fit], sf)
        np.testing.assert_array_equal(used[fit], uf)
        np.testing.assert_array_equal(ext[fit], ef)
        miss = cnt == 0
        np.testing.assert_array_equal(s_out[miss], s0[miss])
        assert (used[miss] == TF.FIRST_EDGE).all() and not ext[miss].any()
