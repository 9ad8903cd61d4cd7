"""NL-NRC on the renderer side (Tong and Hachisuka 2025): training paths and cached renders.

The renderer never sees torch: a *radiance cache* is any object with

    cache.query(records: VertexRecords) -> (n, 3) float array   # predicted I(v), unstylized

where I(v) = Le(v) + integral f L cos is the inner expectation (ARCHITECTURE decision 5); styles
are applied to the prediction, L(v) = g(I(v); theta_v).

* :meth:`NRCSampler.training_paths` traces full paths from random pixels (Russian roulette only
  when ``max_depth`` is unbounded)
  and returns, per vertex, the cache inputs and the ingredients of the bootstrapped target
  T_i = Le_i + D_i + E_i + beta_{i+1} (G_{i+1} - (1 - w_{i+1}) c_{i+1}(Le_{i+1})), with D the
  light-sampling estimate (c(Le): the emitter's style applied to its radiance, or Le without
  ``stylize_emitters``), E escaped environment
  light, G = g(cache(v_{i+1})) and w the MIS weight of BSDF sampling for v_{i+1}'s emission
  (the control-variate convention of the path tree).
* :class:`CachedIntegrator` traces delta-specular chains explicitly, gathers K one-bounce
  samples at the first rough vertex (roughness > 0.05) with the cache at the next vertex, applies
  the style there and propagates back up the chain. A *styled* smooth vertex of a chain (glass,
  mirror) runs the exact side's estimator over its N_d continuations (``exact.inner_samples``),
  as the path tree does, instead of applying g to one sample: both sides then estimate the same
  g(I) there (with ``direct`` both converge to it as N_d grows).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import rng
from ..interaction import env_mis_weight
from ..kernels import path_kernels as K
from ..kernels.bundles import Aovs
from ..styles.base import Theta
from .path_tree import UNBOUNDED_DEPTH, PathTreeIntegrator, depth_bound
from .stats import Timer as _Timer

ROUGH = 0.05
SALT_SMOOTH = 0x5400


@dataclass
class VertexRecords:
    """Vertices for cache queries; every array has one row per vertex.

    p, normal, wo : (n, 3) ; roughness : (n,) ; albedo : (n, 3) ; depth : (n,) int ;
    material, shape : (n,) int ; flags : (n,) int or None ; pixel : (n, 2) or None ;
    occurrence : (n,) int or None ; uv : (n, 2) or None ; emission : (n, 3) radiance the vertex
    emits towards wo (part of I(v)), or None."""

    p: np.ndarray
    normal: np.ndarray
    wo: np.ndarray
    roughness: np.ndarray
    albedo: np.ndarray
    depth: np.ndarray
    material: np.ndarray
    shape: np.ndarray
    flags: np.ndarray | None = None
    pixel: np.ndarray | None = None
    occurrence: np.ndarray | None = None
    uv: np.ndarray | None = None
    emission: np.ndarray | None = None

    def __len__(self):
        return len(self.p)

    def take(self, idx) -> "VertexRecords":
        return VertexRecords(*(None if a is None else a[idx] for a in self._fields()))

    def _fields(self):
        return (self.p, self.normal, self.wo, self.roughness, self.albedo, self.depth, self.material, self.shape,
                self.flags, self.pixel, self.occurrence, self.uv, self.emission)

    @staticmethod
    def concat(parts: list["VertexRecords"]) -> "VertexRecords":
        cols = list(zip(*(r._fields() for r in parts), strict=True))
        return VertexRecords(*(None if c[0] is None else np.concatenate(c) for c in cols))

    def theta_get(self, f):
        return {"position": self.p, "normal": self.normal, "wo": self.wo, "uv": self.uv, "shape_id": self.shape,
                "material_id": self.material, "depth": self.depth, "first_hit": self.depth == 0,
                "occurrence": self.occurrence, "flags": self.flags, "pixel": self.pixel}.get(f)


@dataclass
class TrainingPaths:
    """Vertices of training paths and their target ingredients (rows = vertices).

    le : (n, 3) emission seen ; w_bsdf : (n,) MIS weight of that emission for BSDF sampling ;
    direct : (n, 3) light sampling D ; escaped : (n, 3) environment light of the bounce that
    escaped ; nxt : (n,) row of the next vertex or -1 ; beta_next : (n, 3) BSDF weight to it ;
    style : (n,) style index at the vertex (-1 unstyled)."""

    records: VertexRecords
    le: np.ndarray
    w_bsdf: np.ndarray
    direct: np.ndarray
    escaped: np.ndarray
    nxt: np.ndarray
    beta_next: np.ndarray
    style: np.ndarray
    stats: dict = field(default_factory=dict)


class NRCSampler(PathTreeIntegrator):
    """Training-path sampler and shared helpers of the cached side (a path tree that never branches)."""

    film_extras = ()

    def __init__(self, *a, **k):
        super().__init__(*a, **k)
        self._extra = {}

    def records_of(self, p, frame, d, mat, shape, depth, ps, hits, sel, le) -> VertexRecords:
        """Cache records of the rows ``sel`` of a wavefront; ``le`` (n, 3) is the emission seen."""
        sc = self.scene
        need = self.needs
        uv = None
        if "uv" in need:
            uv = self._vertex_field("uv", sel, depth, p, frame, d, hits.tri, hits.u, hits.v, mat, shape, ps)
        m = mat[sel]
        return VertexRecords(
            p=p[sel], normal=frame[sel, 2], wo=-d[sel], roughness=sc.mat_roughness[m], albedo=sc.mat_albedo[m],
            depth=np.full(len(sel), depth), material=m, shape=shape[sel],
            flags=None if ps.flags is None else ps.flags[sel].copy(),
            pixel=None if ps.pixel is None else ps.pixel[sel],
            occurrence=None if ps.occ is None else ps.occ[sel, m], uv=uv, emission=le[sel])

    def styles_at(self, mat, shape, depth, flags) -> np.ndarray:
        ss = self.styleset
        if not ss.active:
            return np.full(len(mat), -1, np.int64)
        return ss.resolve(mat, shape, depth, flags)

    def apply_styles(self, style: np.ndarray, I: np.ndarray, rec: VertexRecords) -> np.ndarray:
        """g(I; theta) per vertex; unstyled rows unchanged. I : (n, 3)."""
        out = I.copy()
        for k in np.unique(style[style >= 0]):
            g = np.nonzero(style == k)[0]
            s = self.styleset.styles[k]
            sub = rec.take(g)
            out[g] = s(I[g], Theta(len(g), {f: sub.theta_get(f) for f in s.required_fields()}))
        return out

    def cv_emission(self, style: np.ndarray, le: np.ndarray, rec: VertexRecords) -> np.ndarray:
        """c(Le) of the control-variate term: what light sampling returns for this emission, g(Le)
        with ``stylize_emitters`` (NL-NRC) and Le without (the path tree's rule)."""
        return self.apply_styles(style, le, rec) if self.styleset.stylize_emitters else le

    # -- training paths -----------------------------------------------------------------------
    def training_paths(self, n_paths: int, seed: int, iteration: int) -> TrainingPaths:
        """Trace ``n_paths`` full paths from uniformly random pixels (to the depth bound, or ended
        by Russian roulette when it is unbounded)."""
        from .stats import RenderStats

        sc = self.scene
        st = self.stats = RenderStats()
        cam = sc.camera
        integ = sc.integrator
        max_depth = depth_bound(integ)
        # Unbounded paths end by Russian roulette from rr_depth, as in the path tree (a target of a
        # path that roulette ended is Le + D, and survivors' beta is divided by the survival
        # probability: still unbiased). Bounded paths run to the bound without it.
        rr = max_depth == UNBOUNDED_DEPTH
        n_pix = sc.width * sc.height
        # Random pixels: a counter-based stream of the iteration.
        ikey = rng.path_keys(seed ^ 0x5EED, np.arange(n_paths), np.full(n_paths, iteration))
        pix = np.minimum((rng.uniform(ikey, 0) * n_pix).astype(np.int64), n_pix - 1)
        # A distinct camera sample for every (iteration, path), even when two paths pick one pixel.
        slots = 1 << 36
        flat = pix * slots + (iteration * n_paths + np.arange(n_paths)) % slots
        o, d, o32, d32, t32, key = self.camera_rays(flat, slots, seed)
        n = n_paths
        ss = self.styleset
        ps = self.path_state(pix, key)
        beta = np.ones((n, 3))
        eta = np.ones(n)
        prev_pdf = np.ones(n)
        prev_delta = np.ones(n, bool)
        slot = np.arange(n)  # row of each live path's previous vertex in the output, -1 at the camera
        prev_row = np.full(n, -1, np.int64)
        n_em = len(sc.emitters)
        parts, les, wbs, dirs, styles = [], [], [], [], []
        nxt_parts, esc_parts, bnext_parts = [], [], []
        base = 0
        depth = 0
        while len(slot) and depth < max_depth:
            hits = self.tracer.intersect(o32, d32, t32)
            count_em = not (integ.hide_emitters and depth == 0)
            p, ng, frame, wo_l, mat, shape, emit, le, w_b = K.interact_terms(
                hits.tri, hits.u, hits.v, hits.t, d, prev_pdf, prev_delta, count_em, sc.geo,
                sc.lights, False, slot, Aovs(*self._no_aovs(1)), sc.mat_albedo, cam.origin, cam.forward)
            hit = np.nonzero(mat >= 0)[0]
            miss = np.nonzero(mat < 0)[0]
            # Escaped rays: environment light for the previous vertex.
            if sc.env is not None and count_em and len(miss):
                w = env_mis_weight(prev_pdf[miss], prev_delta[miss], n_em)
                has_prev = prev_row[miss] >= 0
                esc_parts.append((prev_row[miss][has_prev], (beta[miss] * sc.env.radiance * w[:, None])[has_prev]))
            if ps.occ is not None:
                ps.occ[hit, mat[hit]] += 1
            rows = base + np.arange(len(hit))
            # Link the previous vertices to these.
            has_prev = prev_row[hit] >= 0
            nxt_parts.append((prev_row[hit][has_prev], rows[has_prev]))
            bnext_parts.append((prev_row[hit][has_prev], beta[hit][has_prev]))
            rec = self.records_of(p, frame, d, mat, shape, depth, ps, hits, hit, le)
            parts.append(rec)
            les.append(le[hit])
            wbs.append(w_b[hit])
            styles.append(self.styles_at(mat[hit], shape[hit], depth, rec.flags))
            if ps.flags is not None and ss.any_flags:
                ps.flags[hit] = ss.update_flags(mat[hit], shape[hit], ps.flags[hit])
            D = np.zeros((len(slot), 3))
            if depth + 1 < max_depth:
                if n_em:
                    self._nee(key, depth, p, ng, frame, wo_l, mat, np.ones((len(slot), 3)), D,
                              np.arange(len(slot)), np.arange(len(slot)), ps)
                o, d, bnew, eta, prev_pdf, prev_delta, alive, _, _ = K.scatter(
                    key, depth, p, ng, frame, wo_l, mat, np.ones((len(slot), 3)), eta, sc.mats,
                    rr and depth + 1 >= integ.rr_depth, sc.extent)
            else:
                alive = np.zeros(len(slot), bool)
                bnew = np.zeros((len(slot), 3))
            dirs.append(D[hit])
            # Next iteration: the live paths, whose previous vertex is this one.
            row_of = np.full(len(slot), -1, np.int64)
            row_of[hit] = rows
            keep = K.compact_index(alive)
            o, d, o32, d32, beta, eta, prev_pdf, prev_delta, slot, key = K.compact_paths(
                keep, o, d, bnew, eta, prev_pdf, prev_delta, slot, key)
            prev_row = row_of[keep]
            ps = ps.take(keep)
            t32 = None
            base += len(hit)
            depth += 1
        total = base
        nxt = np.full(total, -1, np.int64)
        beta_next = np.zeros((total, 3))
        escaped = np.zeros((total, 3))
        for (src, dst), (_, b) in zip(nxt_parts, bnext_parts, strict=True):
            nxt[src] = dst
            beta_next[src] = b
        for src, e in esc_parts:
            escaped[src] += e
            # The escaped bounce's weight is already in e.
        records = VertexRecords.concat(parts) if parts else None
        return TrainingPaths(records, np.concatenate(les), np.concatenate(wbs), np.concatenate(dirs), escaped, nxt,
                             beta_next, np.concatenate(styles), {"rays": dict(st.rays), "vertices": total})

    def targets(self, tp: TrainingPaths, predicted: np.ndarray, td_lambda: float = 0.0) -> np.ndarray:
        """Training targets T_i (n, 3) from the cache's predictions at every vertex.

        ``td_lambda`` = 0 is NL-NRC's bootstrapped one-sample target (the cache at the next
        vertex). With lambda > 0 an *unstyled* next vertex contributes (1 - lambda) cache(v') +
        lambda T(v'), accumulated backwards along the path (lambda = 1: NRC's radiance summed along
        the training suffix, no cache until the next styled vertex). A styled next vertex always
        contributes g(cache(v')): g of a one-sample estimate would be biased. Every choice has
        E[T_i] = I(v_i) at the cache's fixed point; larger lambda propagates multi-bounce light
        without waiting for the cache, at the price of noisier targets."""
        G = self.apply_styles(tp.style, np.maximum(predicted, 0.0), tp.records)
        g_le = self.cv_emission(tp.style, tp.le, tp.records)
        T = tp.le + tp.direct + tp.escaped
        has = tp.nxt >= 0
        if td_lambda <= 0.0:
            cont = G - (1.0 - tp.w_bsdf)[:, None] * g_le  # what v contributes to its parent
            T[has] += tp.beta_next[has] * cont[tp.nxt[has]]
            return T
        # Backwards over depth: the next vertex's target is final before its parent uses it.
        depth = tp.records.depth
        unstyled = tp.style < 0
        for d in range(int(depth.max()) - 1, -1, -1):
            rows = np.nonzero((depth == d) & has)[0]
            j = tp.nxt[rows]
            mixed = (1.0 - td_lambda) * G[j] + td_lambda * T[j]
            I_next = np.where(unstyled[j][:, None], mixed, G[j])
            T[rows] += tp.beta_next[rows] * (I_next - (1.0 - tp.w_bsdf[j])[:, None] * g_le[j])
        return T


class CachedIntegrator(NRCSampler):
    """Cached render: explicit delta chains, K-sample gather at the first rough vertex.

    Parameters
    ----------
    cache : object with ``query(VertexRecords) -> (n, 3)``
    gather : K, one-bounce samples at the gather vertex (0: query the cache at the vertex itself)
    """

    film_extras = ()

    def __init__(self, scene, tracer, styles, exact, cache, gather: int = 16, batch_size: int | None = None):
        super().__init__(scene, tracer, styles, exact, batch_size)
        self.cache = cache
        self.gather = gather
        self.cache_queries = 0

    def trace_samples(self, flat, spp, seed):
        st = self.stats
        n = len(flat)
        o, d, o32, d32, t32, key = self.camera_rays(flat, spp, seed)
        self._aovs = (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.full(n, -1, dtype=np.int64))
        L = self._chain(o, d, o32, d32, t32, key, np.arange(n), self.path_state(flat // spp, key), 0)
        bad = ~np.all(np.isfinite(L), axis=1)
        if np.any(bad):
            st.nan_caught += int(bad.sum())
            L[bad] = 0.0
        return (L, *self._aovs)

    def _chain(self, o, d, o32, d32, t32, key, root, ps, depth, prev_pdf=None, prev_delta=None):
        """Outgoing radiance L (n, 3) at the first vertex of each ray (styles applied)."""
        sc = self.scene
        st = self.stats
        integ = sc.integrator
        n = len(o)
        prev_pdf = np.ones(n) if prev_pdf is None else prev_pdf
        prev_delta = np.ones(n, bool) if prev_delta is None else prev_delta
        max_depth = depth_bound(integ)
        n_em = len(sc.emitters)
        cam = sc.camera
        out = np.zeros((n, 3))
        if depth >= max_depth:
            return out
        with _Timer(st, "intersect"):
            hits = self.tracer.intersect(o32, d32, t32)
            st.rays["camera" if depth == 0 else "bounce"] += n
        count_em = not (integ.hide_emitters and depth == 0)
        with _Timer(st, "interaction"):
            p, ng, frame, wo_l, mat, shape, emit, le, w_b = K.interact_terms(
                hits.tri, hits.u, hits.v, hits.t, d, prev_pdf, prev_delta, count_em, sc.geo,
                sc.lights, depth == 0, root, Aovs(*self._aovs), sc.mat_albedo, cam.origin, cam.forward)
        hit = np.nonzero(mat >= 0)[0]
        miss = np.nonzero(mat < 0)[0]
        if sc.env is not None and count_em and len(miss):
            w = env_mis_weight(prev_pdf[miss], prev_delta[miss], n_em)
            out[miss] = sc.env.radiance * w[:, None]
        if not len(hit):
            return out
        if ps.occ is not None:
            ps.occ[hit, mat[hit]] += 1
        rec = self.records_of(p, frame, d, mat, shape, depth, ps, hits, hit, le)
        style = self.styles_at(mat[hit], shape[hit], depth, rec.flags)
        if ps.flags is not None and self.styleset.any_flags:
            ps.flags[hit] = self.styleset.update_flags(mat[hit], shape[hit], ps.flags[hit])
        I = le[hit].copy()
        if depth + 1 < max_depth:
            rough = sc.mat_roughness[mat[hit]] > ROUGH
            gi = hit[rough]
            if len(gi) and self.gather > 0:
                I[rough] += self._gather(gi, depth, p, ng, frame, wo_l, mat, key, root, ps)
            elif len(gi):
                # No final gather: the cache's prediction of I at the vertex itself (emission included).
                with _Timer(st, "cache_query"):
                    sub = rec if len(gi) == len(hit) else rec.take(np.nonzero(rough)[0])
                    I[rough] = np.maximum(np.asarray(self.cache.query(sub), dtype=np.float64), 0.0)
                self.cache_queries += len(gi)
            smooth = np.nonzero(~rough)[0]
            plain = smooth[style[smooth] < 0]
            if len(plain):
                I[plain] += self._continue(hit[plain], depth, p, ng, frame, wo_l, mat, key, root, ps)
        else:
            smooth = plain = np.zeros(0, np.int64)
        L_hit = self.apply_styles(style, I, rec)
        # Styled smooth vertices (glass, mirrors): the exact side's estimator over its N_d samples
        # (each Le + one continuation traced on), not g of one sample.
        for k in np.unique(style[smooth][style[smooth] >= 0]):
            rows = smooth[style[smooth] == k]
            L_hit[rows] = self._smooth_styled(k, rows, hit, depth, p, ng, frame, wo_l, mat, le, key, root, ps, rec)
        # Light sampling at the parent already covered w_light c(Le) (control variate).
        em = emit[hit] >= 0
        if np.any(em):
            g_le = self.cv_emission(style, le[hit], rec)
            L_hit[em] -= (1.0 - w_b[hit][em])[:, None] * g_le[em]
        out[hit] = L_hit
        return out

    def _smooth_styled(self, k, rows, hit, depth, p, ng, frame, wo_l, mat, le, key, root, ps, rec):
        """L = estimate of g_k(I) at the styled smooth vertices ``hit[rows]`` with the exact side's
        estimator (:meth:`~.path_tree.PathTreeIntegrator.estimator`, N_d samples at this depth),
        each sample X_j = Le + light sampling + one BSDF continuation traced on (:meth:`_chain`)."""
        est = self.estimator(k, depth)
        v = hit[rows]
        state = est.begin(len(v), key[v])
        counts = est.counts(state)
        jmax = int(counts.max())
        # Child indices in groups of about batch_size continuations (as the path tree's _inner).
        group = max(1, self.batch_size // max(len(v), 1))
        for j0 in range(0, jmax, group):
            js = range(j0, min(j0 + group, jmax))
            acts = [np.nonzero(counts > j)[0] for j in js]
            a = np.concatenate(acts)
            child = np.concatenate([np.full(len(x), j, np.int64) for j, x in zip(js, acts, strict=True)])
            x = self._continue(v[a], depth, p, ng, frame, wo_l, mat, key, root, ps, child=child)
            x += le[v[a]]
            start = 0
            for j, aj in zip(js, acts, strict=True):
                est.push(state, j, x[start:start + len(aj)], aj)
                start += len(aj)
        style = self.styleset.styles[k]
        sub = rec.take(rows)
        return est.finish(state, Theta(len(v), {f: sub.theta_get(f) for f in style.required_fields()}))

    def _continue(self, sel, depth, p, ng, frame, wo_l, mat, key, root, ps, child=None):
        """Smooth vertex of a chain: light sampling + one BSDF sample, traced on explicitly.
        ``child`` (len(sel),): sample indices of repeated vertices (their own random streams)."""
        x = np.zeros((len(sel), 3))
        pa, nga, fra, woa, mat_a, _, ka = K.gather_vertices(sel, p, ng, frame, wo_l, mat, np.zeros((len(p), 3)), key)
        if child is not None:
            ka = K.child_keys(ka, child, SALT_SMOOTH + depth)
        ps_a = ps.take(sel)
        rr = depth_bound(self.scene.integrator) == UNBOUNDED_DEPTH and depth + 1 >= self.scene.integrator.rr_depth
        cont = self._one_bounce(ka, depth, (pa, nga, fra, woa, mat_a), x, root[sel], ps_a, rr)
        if cont is not None:
            o, d, o32, d32, beta, prev_pdf, prev_delta, idx, kk, keep, _ = cont
            x[idx] += beta * self._chain(o, d, o32, d32, None, kk, root[sel][keep], ps_a.take(keep), depth + 1,
                                         prev_pdf, prev_delta)
        return x

    def _gather(self, sel, depth, p, ng, frame, wo_l, mat, key, root, ps):
        """Mean over K samples of D + beta (g(cache(next)) - w_light g(Le(next))) + escaped light."""
        sc = self.scene
        st = self.stats
        integ = sc.integrator
        K_ = self.gather
        m = len(sel)
        rows = np.tile(np.arange(m), K_)
        child = np.repeat(np.arange(K_), m)
        pa, nga, fra, woa, mat_a, _, ka = K.gather_vertices(sel[rows], p, ng, frame, wo_l, mat,
                                                            np.zeros((len(p), 3)), key)
        kj = K.child_keys(ka, child, 0xCAC4E + depth)
        x = np.zeros((len(rows), 3))
        ps_a = ps.take(sel[rows])
        cont = self._one_bounce(kj, depth, (pa, nga, fra, woa, mat_a), x, root[sel][rows], ps_a, False)
        if cont is not None:
            o, d, o32, d32, beta, prev_pdf, prev_delta, idx, kk, keep, _ = cont
            with _Timer(st, "intersect"):
                hits = self.tracer.intersect(o32, d32, None)
                st.rays["bounce"] += len(keep)
            nd = depth + 1
            count_em = True
            n_em = len(sc.emitters)
            cam = sc.camera
            p2, ng2, fr2, wo2, mat2, shape2, emit2, le2, w_b2 = K.interact_terms(
                hits.tri, hits.u, hits.v, hits.t, d, prev_pdf, prev_delta, count_em, sc.geo,
                sc.lights, False, idx, Aovs(*self._no_aovs(1)), sc.mat_albedo, cam.origin, cam.forward)
            psk = ps_a.take(keep)  # flags already hold what the gather vertex wrote
            h = np.nonzero(mat2 >= 0)[0]
            miss = np.nonzero(mat2 < 0)[0]
            if sc.env is not None and len(miss):
                w = env_mis_weight(prev_pdf[miss], prev_delta[miss], n_em)
                x[idx[miss]] += beta[miss] * sc.env.radiance * w[:, None]
            if len(h):
                if psk.occ is not None:
                    psk.occ[h, mat2[h]] += 1
                rec = self.records_of(p2, fr2, d, mat2, shape2, nd, psk, hits, h, le2)
                with _Timer(st, "cache_query"):
                    pred = np.maximum(np.asarray(self.cache.query(rec), dtype=np.float64), 0.0)
                self.cache_queries += len(h)
                if nd + 1 >= depth_bound(integ):
                    pred = le2[h]  # the last vertex has only its emission
                style = self.styles_at(mat2[h], shape2[h], nd, rec.flags)
                G = self.apply_styles(style, pred, rec)
                em = emit2[h] >= 0
                if np.any(em):
                    g_le = self.cv_emission(style, le2[h], rec)
                    G[em] -= (1.0 - w_b2[h][em])[:, None] * g_le[em]
                x[idx[h]] += beta[h] * G
        return x.reshape(K_, m, 3).mean(axis=0)

