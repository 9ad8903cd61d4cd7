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
  (the control-variate convention of the path tree). With ``through_smooth`` an unstyled smooth
  v_{i+1} (glass, a mirror) contributes its own target in place of G, as the cached render traces
  through such vertices instead of querying the cache there.
* :class:`CachedIntegrator` traces delta-specular chains explicitly, gathers K one-bounce
  samples at the first rough vertex (roughness > 0.05) with the cache at the next vertex, applies
  the style there and propagates back up the chain. A *styled* smooth vertex of a chain (glass,
  mirror) runs the exact side's estimator over its N_d continuations (``exact.inner_samples``),
  as the path tree does, instead of applying g to one sample: both sides then estimate the same
  g(I) there (with ``direct`` both converge to it as N_d grows).

A cache may declare ``split_direct = True``: its query then predicts R(v) = I(v) - Le(v) - E[D(v)],
what is left of I after the vertex's emission and its light-sampling estimate D (MIS-weighted, as
the paths take it). Its training targets drop Le_i + D_i and read the next vertex's I as
Le + D + R there (one light sample, as the path has it); the cached render adds Le and the mean of
``direct_samples`` light samples where it queries, so the cache's error weighs only on the light
that arrives by more than one bounce (and the BSDF-sampled share of the direct light). Where a
*styled* vertex follows (a target's next vertex, a gather's), its one light sample sits inside
g: a mollification the full cache does not have, so the split suits styles at the first hit.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import rng
from ..kernels.bundles import aovs
from ..scene import UNBOUNDED_DEPTH
from .base import Integrator, camera_rays, offset_camera
from .batch import PathBatch
from .path_tree import INNER_I_AOVS, write_inner_i
from .stats import RenderStats, Timer
from .styling import StyleEval, drop_rows, hold_style_parts
from .vertex import CACHE_COLUMNS, VertexRecords, hit_records

__all__ = ["ROUGH", "CachedIntegrator", "NRCSampler", "TrainingPaths", "VertexRecords"]

ROUGH = 0.05
SALT_SMOOTH = 0x5400
SALT_GATHER = 0xCAC4E
SALT_DIRECT = 0xD1EC7


def cache_records(styling: StyleEval, v, sel, state) -> VertexRecords:
    """Cache records of the rows ``sel`` of interactions ``v`` (path state ``state``): the cache's
    inputs and every theta column the scene's styles read."""
    return hit_records(styling.scene, v, sel, state, CACHE_COLUMNS | styling.theta_columns, lifter=styling.tone_lifter)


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
    #: (n, 3) what next vertices that a vertex test ended return, beta included (0 elsewhere).
    fixed: np.ndarray | None = None


#: Rough materials up to this roughness count as glossy (:func:`glossy_materials`).
GLOSSY = 0.5


def glossy_materials(scene) -> np.ndarray:
    """(n_materials,) bool: rough materials whose I depends sharply on the view direction, those
    with roughness <= GLOSSY (rough metal) and those with a delta coat over a rough base
    (plastic's specular coat over its diffuse base)."""
    r = scene.mat_roughness
    return (r > ROUGH) & ((r <= GLOSSY) | scene.mat_delta_coat)


class NRCSampler:
    """Training paths of the cache and their bootstrapped targets (a path that never branches).

    Parameters are those of :class:`~.path_tree.PathTreeIntegrator`; it holds a
    :class:`~.styling.StyleEval` and a :class:`~.engine.VertexStep`."""

    def __init__(self, scene, tracer, styles, exact, batch_size: int | None = None, split_direct: bool = False):
        self.scene = scene
        self.tracer = tracer
        self.stats = RenderStats()
        #: the cache predicts I - Le - E[D] (module docstring), not I
        self.split_direct = split_direct
        hold_style_parts(self, scene, styles, exact)

    def full_I(self, tp: TrainingPaths, predicted: np.ndarray) -> np.ndarray:
        """I (n, 3) at the training vertices from the cache's ``predicted`` (n, 3): the prediction
        itself, or with ``split_direct`` Le + D + the prediction (the path's one light sample)."""
        I = np.maximum(predicted, 0.0)
        return tp.le + tp.direct + I if self.split_direct else I

    def apply_styles(self, style: np.ndarray, I: np.ndarray, rec: VertexRecords) -> np.ndarray:
        """g(I; theta) per vertex; unstyled rows unchanged. I : (n, 3)."""
        return self.styling.apply(style, I, rec)

    def cv_emission(self, style: np.ndarray, le: np.ndarray, rec: VertexRecords) -> np.ndarray:
        """c(Le) of the control-variate term (:meth:`StyleEval.cv_emission`)."""
        return self.styling.cv_emission(style, le, rec)

    # -- training paths -----------------------------------------------------------------------
    def training_paths(self, n_paths: int, seed: int, iteration: int) -> TrainingPaths:
        """Trace ``n_paths`` full paths from uniformly random pixels (to the depth bound, or ended
        by Russian roulette when it is unbounded)."""
        sc = self.scene
        st = self.stats = RenderStats()
        integ = sc.integrator
        styling, step, ss = self.styling, self.step, self.styleset
        max_depth = integ.depth_bound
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
        rays = camera_rays(sc, flat, slots, seed, st)
        batch = PathBatch.start(rays, styling.path_state(pix, rays[5]))
        if self.blocks is not None:
            self.blocks.start(batch, offset_camera(sc, flat, slots, seed, st))
        # Row of each live path's previous vertex in the output, -1 at the camera.
        prev_row = np.full(n_paths, -1, np.int64)
        parts, les, wbs, dirs, styles = [], [], [], [], []
        nxt_parts, esc_parts, bnext_parts, fixed_parts = [], [], [], []
        base = 0
        while len(batch) and batch.depth < max_depth:
            depth = batch.depth
            if self.blocks is not None:
                self.blocks.observe("train", batch.ref, batch.root, depth)
            count_em = not (integ.hide_emitters and depth == 0)
            v = step.arrive(batch, count_em)
            hit = np.nonzero(v.mat >= 0)[0]
            # Escaped rays: environment light for the previous vertex (unless a test ended them).
            esc = step.escaped(batch, v, count_em)
            if self.blocks is not None:
                self.blocks.at_vertices(batch, hit, v)
            if ss.tests:
                ended = styling.run_tests(batch, v, hit, batch.state.flags)
                if ended is not None:
                    # A vertex a test ended is no training sample: what it returns goes to its
                    # parent's target directly.
                    e, radiance, scale = ended
                    has_prev = prev_row[e] >= 0
                    fixed_parts.append((prev_row[e][has_prev], (batch.beta[e] * radiance)[has_prev]))
                    hit = hit[~np.isin(hit, e)]
                    if esc is not None:
                        esc = drop_rows(esc, e)
                    if scale is not None:
                        batch.beta = batch.beta * scale
            if esc is not None:
                has_prev = prev_row[esc[0]] >= 0
                esc_parts.append((prev_row[esc[0]][has_prev], esc[1][has_prev]))
            rows = base + np.arange(len(hit))
            # Link the previous vertices to these.
            has_prev = prev_row[hit] >= 0
            nxt_parts.append((prev_row[hit][has_prev], rows[has_prev]))
            bnext_parts.append((prev_row[hit][has_prev], batch.beta[hit][has_prev]))
            rec = cache_records(styling, v, hit, batch.state)
            parts.append(rec)
            les.append(v.le[hit])
            wbs.append(v.w_b[hit])
            styles.append(styling.resolve(v.mat[hit], v.shape[hit], depth, rec.flags))
            flags = batch.state.flags
            if flags is not None and ss.any_flags:
                flags[hit] = ss.update_flags(v.mat[hit], v.shape[hit], flags[hit])
            D = np.zeros((len(batch), 3))
            last = depth + 1 >= max_depth
            # The vertices that go on (a vertex test may have ended some).
            live = np.full(len(batch), -1, np.int64)
            live[hit] = v.mat[hit]
            if not last:
                ones = np.ones((len(batch), 3))
                step.light(batch, v, live, ones, D, np.arange(len(batch)))
            dirs.append(D[hit])
            if last:
                base += len(hit)
                break
            # Next iteration: the live paths, whose previous vertex is this one.
            row_of = np.full(len(batch), -1, np.int64)
            row_of[hit] = rows
            batch = step.scatter(batch, v, live, np.ones((len(batch), 3)), rr and depth + 1 >= integ.rr_depth,
                                 slot=row_of)
            prev_row = batch.slot
            base += len(hit)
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
        fixed = np.zeros((total, 3))
        for src, f in fixed_parts:
            np.add.at(fixed, src, f)
        records = VertexRecords.concat(parts) if parts else None
        return TrainingPaths(records, np.concatenate(les), np.concatenate(wbs), np.concatenate(dirs), escaped, nxt,
                             beta_next, np.concatenate(styles), {"rays": dict(st.rays), "vertices": total}, fixed)

    def query_vertices(self, tp: TrainingPaths, gather: int = 0, gather_glossy: int = 0) -> np.ndarray:
        """(n,) bool: the training vertices of the kind a cached render queries. With ``gather``
        = 0 that is a path's first rough vertex (the camera's first hit, or the first vertex
        after a chain of smooth ones: glass, mirrors); with a gather, the vertex after it (and
        after the glossy first rough vertices with ``gather_glossy``)."""
        rec = tp.records
        n = len(rec)
        rough = rec.roughness > ROUGH
        chain = rec.depth == 0  # every vertex before this one was smooth
        first = np.zeros(n, bool)
        for d in range(int(rec.depth.max()) + 1 if n else 0):
            rows = np.nonzero((rec.depth == d) & chain)[0]
            first[rows] = rough[rows]
            go = rows[~rough[rows] & (tp.nxt[rows] >= 0)]
            chain[tp.nxt[go]] = True
        gathered = first.copy() if gather > 0 else np.zeros(n, bool)
        if gather_glossy > 0:
            gathered |= first & glossy_materials(self.scene)[rec.material]
        out = first & ~gathered
        has = gathered & (tp.nxt >= 0)
        out[tp.nxt[has]] = True
        return out

    def sensitivity(self, tp: TrainingPaths, predicted: np.ndarray, delta: float = 0.05) -> np.ndarray:
        """(n,) how strongly each vertex's style turns a relative error of ``delta`` in I into
        an error of L = g(I): mean over channels of |g(I (1 + delta)) - g(I (1 - delta))| /
        (2 delta (|g(I)| + 0.01)), at the predicted I (n, 3). 1 for an unstyled (identity)
        vertex with bright I; 0 inside a cel or toon band; large at its edges."""
        I = self.full_I(tp, predicted)
        st, rec = tp.style, tp.records
        hi = self.styling.apply(st, I * (1.0 + delta), rec)
        lo = self.styling.apply(st, I * (1.0 - delta), rec)
        g = self.styling.apply(st, I, rec)
        return np.mean(np.abs(hi - lo) / (2.0 * delta * (np.abs(g) + 0.01)), axis=1)

    @staticmethod
    def traced_through(tp: TrainingPaths) -> np.ndarray:
        """(n,) bool: the unstyled smooth training vertices (roughness <= ROUGH: glass, mirrors),
        which the cached render traces through instead of querying the cache (``through_smooth``
        in :meth:`targets`; the trainer does not draw them unless a gather queries them)."""
        return (tp.style < 0) & (tp.records.roughness <= ROUGH)

    def targets(self, tp: TrainingPaths, predicted: np.ndarray, td_lambda: float = 0.0,
                through_smooth: bool = False) -> np.ndarray:
        """Training targets T_i (n, 3) from the cache's predictions at every vertex.

        ``td_lambda`` = 0 is NL-NRC's bootstrapped one-sample target (the cache at the next
        vertex). With lambda > 0 an *unstyled* next vertex contributes (1 - lambda) cache(v') +
        lambda T(v'), accumulated backwards along the path (lambda = 1: NRC's radiance summed along
        the training suffix, no cache until the next styled vertex). A styled next vertex always
        contributes g(cache(v')): g of a one-sample estimate would be biased. Every choice has
        E[T_i] = I(v_i) at the cache's fixed point; larger lambda propagates multi-bounce light
        without waiting for the cache, at the price of noisier targets.

        ``through_smooth``: an unstyled *smooth* next vertex (roughness <= ROUGH: glass, a mirror)
        contributes its own target T(v') whatever lambda is, so a path's light through a delta
        chain reaches the rough vertex before it unmollified by the cache, which cannot follow a
        delta response's dependence on the view; the cached render traces such chains too.

        With ``split_direct`` the targets are of R = I - Le - E[D] (``predicted`` is R too): Le_i + D_i
        are left out, and the next vertex's I is Le + D + R there; T_split = T - Le_i - D_i exactly
        when the predictions differ by Le + D (tests/test_cache_split.py)."""
        G = self.styling.apply(tp.style, self.full_I(tp, predicted), tp.records)
        g_le = self.styling.cv_emission(tp.style, tp.le, tp.records)
        own = tp.le + tp.direct  # what T_i holds of the vertex itself
        T = tp.escaped.copy() if self.split_direct else own + tp.escaped
        if tp.fixed is not None:
            T = T + tp.fixed
        has = tp.nxt >= 0
        unstyled = tp.style < 0
        lam = np.full(len(T), td_lambda)
        if through_smooth:
            lam[self.traced_through(tp)] = 1.0
        if not np.any(lam > 0.0):
            cont = G - (1.0 - tp.w_bsdf)[:, None] * g_le  # what v contributes to its parent
            T[has] += tp.beta_next[has] * cont[tp.nxt[has]]
            return T
        # Backwards over depth: the next vertex's target is final before its parent uses it.
        depth = tp.records.depth
        for d in range(int(depth.max()) - 1, -1, -1):
            rows = np.nonzero((depth == d) & has)[0]
            j = tp.nxt[rows]
            T_j = T[j] + own[j] if self.split_direct else T[j]  # the next vertex's full I
            mixed = (1.0 - lam[j])[:, None] * G[j] + lam[j][:, None] * T_j
            I_next = np.where(unstyled[j][:, None], mixed, G[j])
            T[rows] += tp.beta_next[rows] * (I_next - (1.0 - tp.w_bsdf[j])[:, None] * g_le[j])
        return T


class CachedIntegrator(Integrator):
    """Cached render: explicit delta chains, K-sample gather at the first rough vertex.

    Parameters
    ----------
    scene, tracer, styles, exact : as :class:`~.path_tree.PathTreeIntegrator`
    cache : object with ``query(VertexRecords) -> (n, 3)``
    gather : K, one-bounce samples at the gather vertex (0: query the cache at the vertex itself)
    gather_glossy : K at glossy rough vertices (:func:`glossy_materials`) where it exceeds ``gather``:
        the cache is then queried one bounce later, where I is a smoother function of the view
    direct_samples : light samples where a ``split_direct`` cache is queried at the vertex itself
        (gather 0; each gather sample's next vertex takes one)
    """

    def __init__(self, scene, tracer, styles, exact, cache, gather: int = 16, batch_size: int | None = None,
                 gather_glossy: int = 0, direct_samples: int = 16):
        super().__init__(scene, tracer, batch_size)
        hold_style_parts(self, scene, styles, exact)
        self.cache = cache
        self.split_direct = bool(getattr(cache, "split_direct", False))
        if direct_samples < 1:
            raise ValueError(f"direct_samples must be >= 1, got {direct_samples}")
        self.direct_samples = int(direct_samples)
        self.gather = gather
        self.gather_glossy = gather_glossy
        self.glossy = glossy_materials(scene)
        self.cache_queries = 0

    def apply_styles(self, style: np.ndarray, I: np.ndarray, rec: VertexRecords) -> np.ndarray:
        """g(I; theta) per vertex; unstyled rows unchanged (override to change what is applied)."""
        return self.styling.apply(style, I, rec)

    def cv_emission(self, style: np.ndarray, le: np.ndarray, rec: VertexRecords) -> np.ndarray:
        return self.apply_styles(style, le, rec) if self.styleset.stylize_emitters else le

    film_extras = INNER_I_AOVS

    def trace_samples(self, flat, spp, seed):
        rays = self.camera_rays(flat, spp, seed)
        batch = PathBatch.start(rays, self.styling.path_state(flat // spp, rays[5]))
        if self.blocks is not None:
            self.blocks.start(batch, offset_camera(self.scene, flat, spp, seed, self.stats))
        aov = aovs(len(flat))
        extra = {k: np.zeros(len(flat)) for k in self.film_extras}
        L = self._chain(batch, aov, extra)
        return (self.finish(L), *aov, extra)

    def _query(self, rec: VertexRecords) -> np.ndarray:
        with Timer(self.stats, "cache_query"):
            pred = np.maximum(np.asarray(self.cache.query(rec), dtype=np.float64), 0.0)
        self.cache_queries += len(rec)
        return pred

    def _chain(self, batch: PathBatch, aov=None, extra=None) -> np.ndarray:
        """Outgoing radiance L (n, 3) at the first vertex of each path of ``batch`` (styles applied,
        its beta not included). ``extra`` (the camera wavefront's): :data:`INNER_I_AOVS` of its
        rough styled vertices are written there."""
        sc = self.scene
        integ = sc.integrator
        max_depth = integ.depth_bound
        depth = batch.depth
        out = np.zeros((len(batch), 3))
        if depth >= max_depth:
            return out
        if self.blocks is not None:
            self.blocks.observe("chain", batch.ref, batch.root, depth)
        count_em = not (integ.hide_emitters and depth == 0)
        v = self.step.arrive(batch, count_em, aov if depth == 0 else None)
        hit = np.nonzero(v.mat >= 0)[0]
        esc = self.step.escaped(batch, v, count_em, weighted=False)
        if esc is not None:
            out[esc[0]] = esc[1]
        if self.blocks is not None:
            self.blocks.at_vertices(batch, hit, v)
        state = batch.state
        scale = None
        if self.styleset.tests:
            ended = self.styling.run_tests(batch, v, hit, state.flags)
            if ended is not None:
                # A path a vertex test ended returns its colour, in place of the environment's at
                # a miss (the chain's throughput up to here is the caller's); a scale applies to
                # all the vertex returns.
                e, out[ended[0]], scale = ended
                hit = hit[~np.isin(hit, e)]
        if not len(hit):
            return out
        rec = cache_records(self.styling, v, hit, state)
        style = self.styling.resolve(v.mat[hit], v.shape[hit], depth, rec.flags)
        if state.flags is not None and self.styleset.any_flags:
            state.flags[hit] = self.styleset.update_flags(v.mat[hit], v.shape[hit], state.flags[hit])
        I = v.le[hit].copy()
        if depth + 1 < max_depth:
            rough = sc.mat_roughness[v.mat[hit]] > ROUGH
            k_of = self.gather_counts(v.mat[hit])
            for K_ in np.unique(k_of[rough]):
                a = np.nonzero(rough & (k_of == K_))[0]
                if K_ > 0:
                    I[a] += self._gather(batch, v, hit[a], int(K_))
                else:
                    # No final gather: the cache's prediction of I at the vertex itself (emission
                    # included), or of what light sampling leaves, with Le + D added here.
                    pred = self._query(rec if len(a) == len(hit) else rec.take(a))
                    if self.split_direct:
                        I[a] += pred + self._direct(batch, v, hit[a], self.direct_samples)
                    else:
                        I[a] = pred
            if extra is not None:
                fi = np.nonzero(rough & (style >= 0))[0]
                write_inner_i(extra, batch.root[hit[fi]], I[fi])
            smooth = np.nonzero(~rough)[0]
            plain = smooth[style[smooth] < 0]
            if len(plain):
                I[plain] += self._continue(batch, v, hit[plain])
        else:
            smooth = np.zeros(0, np.int64)
        L_hit = self.apply_styles(style, I, rec)
        # Styled smooth vertices (glass, mirrors): the exact side's estimator over its N_d samples
        # (each Le + one continuation traced on), not g of one sample.
        for k in np.unique(style[smooth][style[smooth] >= 0]):
            rows = smooth[style[smooth] == k]
            L_hit[rows] = self._smooth_styled(k, batch, v, hit[rows], rec.take(rows))
        # Light sampling at the parent already covered w_light c(Le) (control variate).
        em = v.emit[hit] >= 0
        if np.any(em):
            g_le = self.cv_emission(style, v.le[hit], rec)
            L_hit[em] -= (1.0 - v.w_b[hit][em])[:, None] * g_le[em]
        out[hit] = L_hit if scale is None else L_hit * scale[hit]
        return out

    def _smooth_styled(self, k, batch, v, sel, rec) -> np.ndarray:
        """L = estimate of g_k(I) at the styled smooth vertices ``sel`` with the exact side's
        estimator (N_d samples at this depth, :meth:`StyleEval.run_estimator`), each sample
        X_j = Le + light sampling + one BSDF continuation traced on (:meth:`_chain`)."""
        style = self.styleset.styles[k]

        def samples(a, child):
            return self._continue(batch, v, sel[a], child) + v.le[sel[a]]

        Lv, _ = self.styling.run_estimator(k, v.depth, batch.key[sel], self.batch_size, samples,
                                           self.styling.theta(style, rec))
        return Lv

    def _continue(self, batch, v, sel, child=None) -> np.ndarray:
        """Smooth vertices ``sel`` of a chain: light sampling + one BSDF sample, traced on
        explicitly. ``child`` (len(sel),): sample indices of repeated vertices (their own random
        streams)."""
        integ = self.scene.integrator
        x = np.zeros((len(sel), 3))
        rr = integ.depth_bound == UNBOUNDED_DEPTH and v.depth + 1 >= integ.rr_depth
        nxt = self.step.branch(v, batch.key, sel, x, batch.root[sel], batch.state.take(sel), rr, child,
                               SALT_SMOOTH + v.depth, batch.ref[sel])
        if nxt is not None:
            x[nxt.slot] += nxt.beta * self._chain(nxt)
        return x

    def _direct(self, batch, v, sel, K_: int) -> np.ndarray:
        """Mean of K_ light samples (m, 3) at the vertices ``sel`` (m,) of ``v``: D, as a training
        path takes it (MIS-weighted); a vertex's K_ samples are the points of one randomly shifted
        lattice (VertexStep.light_at)."""
        m = len(sel)
        rows = sel[np.tile(np.arange(m), K_)]
        x = np.zeros((len(rows), 3))
        self.step.light_at(v, batch.key, rows, x, batch.root[rows], batch.state.take(rows), np.repeat(np.arange(K_), m),
                           SALT_DIRECT + v.depth, batch.ref[rows])
        return x.reshape(K_, m, 3).mean(axis=0)

    def gather_counts(self, mat: np.ndarray) -> np.ndarray:
        """(n,) one-bounce samples K at rough vertices of materials ``mat`` (n,): ``gather``, or
        ``gather_glossy`` where that is larger and the material is glossy (:func:`glossy_materials`)."""
        k = np.full(len(mat), self.gather, np.int64)
        if self.gather_glossy > self.gather:
            k[self.glossy[mat]] = self.gather_glossy
        return k

    def _gather(self, batch, v, sel, K_: int) -> np.ndarray:
        """Mean over K_ samples of D + beta (g(cache(next)) - w_light g(Le(next))) + escaped light."""
        integ = self.scene.integrator
        m = len(sel)
        rows = sel[np.tile(np.arange(m), K_)]
        child = np.repeat(np.arange(K_), m)
        x = np.zeros((len(rows), 3))
        nxt = self.step.branch(v, batch.key, rows, x, batch.root[rows], batch.state.take(rows), False, child,
                               SALT_GATHER + v.depth, batch.ref[rows])
        if nxt is not None:
            if self.blocks is not None:
                self.blocks.observe("gather", nxt.ref, nxt.root, nxt.depth)
            nd = nxt.depth
            v2 = self.step.arrive(nxt, True)
            esc = self.step.escaped(nxt, v2, True)
            h = np.nonzero(v2.mat >= 0)[0]
            if self.blocks is not None:
                self.blocks.at_vertices(nxt, h, v2)
            scale = None
            if self.styleset.tests:
                ended = self.styling.run_tests(nxt, v2, h, nxt.state.flags)
                if ended is not None:
                    e, radiance, scale = ended
                    x[nxt.slot[e]] += nxt.beta[e] * radiance
                    h = h[~np.isin(h, e)]
                    if esc is not None:
                        esc = drop_rows(esc, e)
            if esc is not None:
                x[nxt.slot[esc[0]]] += esc[1]
            if len(h):
                # The path state already holds what the gather vertex wrote.
                rec = cache_records(self.styling, v2, h, nxt.state)
                pred = self._query(rec)
                if nd + 1 >= integ.depth_bound:
                    pred = v2.le[h]  # the last vertex has only its emission
                elif self.split_direct:
                    # Le + one light sample + the rest (as a training path's next vertex has it)
                    D2 = np.zeros((len(nxt), 3))
                    live = np.full(len(nxt), -1, np.int64)
                    live[h] = v2.mat[h]
                    self.step.light(nxt, v2, live, np.ones((len(nxt), 3)), D2, np.arange(len(nxt)))
                    pred = pred + v2.le[h] + D2[h]
                style = self.styling.resolve(v2.mat[h], v2.shape[h], nd, rec.flags)
                G = self.apply_styles(style, pred, rec)
                em = v2.emit[h] >= 0
                if np.any(em):
                    g_le = self.cv_emission(style, v2.le[h], rec)
                    G[em] -= (1.0 - v2.w_b[h][em])[:, None] * g_le[em]
                x[nxt.slot[h]] += nxt.beta[h] * (G if scale is None else G * scale[h])
        return x.reshape(K_, m, 3).mean(axis=0)
