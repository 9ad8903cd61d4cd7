"""The exact side: the SRE path tree (West and Mukherjee 2024, Alg. 1) in a wavefront.

At a vertex with a style g and N_d inner samples, L(v) = estimate of g(I(v)) from N_d i.i.d.
samples X_j = Le(v) + D_j + beta_j L(child_j), each child a full recursive sub-path. Children
are processed depth-first by child index and breadth-first over all the vertices of a wavefront,
with online accumulators, so memory grows with the number of styled depths, not with N.
Unstyled vertices (no style, or identity with one sample) do not branch: they are the base
path tracer's vertices.

Conventions (ARCHITECTURE decision 4, THEORY.md 8.10):

* emission is inside g; hide_emitters removes it at the camera vertex;
* light sampling reaches an emitter point y and returns c_y(Le(y)) with c = g_y (NL-NRC's rule,
  y's style applied with y's theta) or, with ``exact.stylize_emitters: false``, c = identity;
* MIS: a vertex v reached by BSDF sampling adds beta (L(v) - w_light(v) c_v(Le(v))), where
  w_light = 1 - w_bsdf is the light-sampling MIS weight of v's emission. Light sampling adds
  w_light c_y(Le(y)), so the sum is an unbiased estimate of the BSDF-sampling one (light
  sampling acts as a control variate) whichever c is chosen: stylize_emitters changes the
  variance, not the image; for the identity style it is exactly the base tracer's MIS.
"""

from __future__ import annotations

import numpy as np

from ..interaction import env_mis_weight
from ..kernels import path_kernels as K
from ..kernels.bundles import Aovs, path_arrays, shadow_rays
from ..scene import UNBOUNDED_DEPTH  # noqa: F401  (re-exported for the cache and training)
from ..styles.base import Theta
from ..styles.estimators import Chebyshev, Direct, PowerSeries, inner_variance
from . import path_wavefront
from .path_wavefront import PathTracer
from .stats import RenderStats
from .stats import Timer as _Timer

SALT_CHILD = 0x7EE
def depth_bound(integrator) -> int:
    """The segment bound of ``integrator.max_depth`` (:attr:`IntegratorSettings.depth_bound`)."""
    return integrator.depth_bound


def barycentrics(tri_p: np.ndarray, tri: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(b1, b2) of points y (n, 3) on triangles ``tri`` (n,) (least squares in the plane)."""
    a = tri_p[tri, 0]
    e1, e2, r = tri_p[tri, 1] - a, tri_p[tri, 2] - a, y - a
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    r1, r2 = (r * e1).sum(1), (r * e2).sum(1)
    det = d11 * d22 - d12 * d12
    det = np.where(det != 0.0, det, 1.0)
    return (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det


def theta_field(f, sc, sel, depth, p, normal, wo, tri, b1, b2, mat, shape, flags, occ, pixel):
    """One theta field at the rows ``sel`` of a set of vertices: the single definition used at
    BSDF hits, light-sampled emitter points and cache records.

    p, normal, wo : (n, 3) position, shading normal (facing the viewer for two-sided materials),
    unit direction to the previous vertex ; tri, b1, b2 : (n,) triangle and barycentrics (uv is
    interpolated there) ; mat, shape : (n,) ; flags : (n,) path state written by *earlier*
    vertices (before this vertex's own ``then:``) or None ; occ : (n,) times the vertex's material
    occurs on the branch, this vertex included, or None ; pixel : (n, 2) or None."""
    if f == "position":
        return p[sel]
    if f == "normal":
        return normal[sel]
    if f == "wo":
        return wo[sel]
    if f == "uv":
        uv = sc.tri_uv[tri[sel]]
        c1, c2 = b1[sel, None], b2[sel, None]
        return (1 - c1 - c2) * uv[:, 0] + c1 * uv[:, 1] + c2 * uv[:, 2]
    if f == "shape_id":
        return shape[sel]
    if f == "material_id":
        return mat[sel]
    if f == "depth":
        return np.full(len(sel), depth)
    if f == "first_hit":
        return np.full(len(sel), depth == 0)
    if f == "occurrence":
        return occ[sel]
    if f == "flags":
        return flags[sel]
    if f == "pixel":
        return pixel[sel]
    # Styles are checked when they are made (styles.base.check_needs): reaching here is a bug.
    raise ValueError(f"theta field {f!r} is not built (declared fields only; aux_frame and lifted_s are reserved)")


class PathState:
    """Per-path state carried down a branch: path-state flags, material occurrence counts,
    camera image coordinate. Each field is None unless a style or binding needs it."""

    __slots__ = ("flags", "occ", "pixel")

    def __init__(self, flags, occ, pixel):
        self.flags, self.occ, self.pixel = flags, occ, pixel

    def take(self, idx) -> "PathState":
        return PathState(*(None if a is None else a[idx] for a in (self.flags, self.occ, self.pixel)))


class PathTreeIntegrator(PathTracer):
    """Exact SRE renderer.

    Parameters
    ----------
    scene : Scene
    tracer : EmbreeTracer or NumpyTracer
    styles : StyleSet
    exact : ExactConfig (estimator, inner samples per depth)
    """

    film_extras = ("tree_nodes", "style_evals", "inner_variance")
    streams_parts = False
    #: Children whose sub-paths cannot be styled are traced like the base tracer's paths, in
    #: parts on the workers (:meth:`_plain_children`); False sends them the general way (tests
    #: compare the two).
    fuse_plain_children: bool = True

    def __init__(self, scene, tracer, styles, exact, batch_size: int | None = None):
        super().__init__(scene, tracer, batch_size)
        self.styleset = styles
        self.exact = exact
        self.needs = styles.needs()
        self.theta_computed: dict[str, int] = {}
        self._estimators: dict = {}
        for s in styles.styles:
            if exact.estimator != "direct" and not s.channelwise:
                from ..errors import ConfigError

                raise ConfigError(f"estimator {exact.estimator!r} needs a per-channel style; "
                                  f"{s.label!r} ({s.name}) works with 'direct' only", "exact.estimator")

    # -- estimators -------------------------------------------------------------------------
    def default_batch(self) -> int:
        return path_wavefront.DEFAULT_BATCH

    def estimator(self, k: int, depth: int):
        n = self.exact.n_at(depth)
        style = self.styleset.styles[k]
        # The fitted map depends on the depth through indirect_scale (Style.scalar_at).
        key = (k, n, style.depth_scale(depth))
        if key not in self._estimators:
            e = self.exact
            if e.estimator == "direct":
                est = Direct(n, style)
            elif e.estimator == "chebyshev":
                c = e.chebyshev
                est = Chebyshev(style.scalar_at(depth), c.degree, c.lo, c.hi, max(n, c.degree))
            else:
                if not hasattr(style, "taylor"):
                    from ..errors import ConfigError

                    raise ConfigError(f"power_series needs a style with Taylor coefficients (gamma); got "
                                      f"{style.name!r}", "exact.estimator")
                c = e.power_series
                est = PowerSeries(style.taylor_at(depth), c.q, c.oversample, c.pilot, c.floor, radius=c.radius,
                                  fallback=style.scalar_at(depth))
            self._estimators[key] = est
        return self._estimators[key]

    def _no_aovs(self, n):
        """AOV sinks for paths that start below the camera vertex (never written)."""
        return (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.zeros(n, np.int64))

    def _may_style(self, ps) -> bool:
        """False when no vertex of these paths can be styled: no styles, or every path disabled
        and no binding that could enable it again (``then: enable`` / ``then: switch``)."""
        ss = self.styleset
        if not ss.active:
            return False
        return ps.flags is None or ss.can_reenable or bool(np.any(ps.flags != -1))

    # -- theta --------------------------------------------------------------------------------
    def theta(self, needs, n, get) -> Theta:
        """Build theta with exactly the fields in ``needs``; ``get(field)`` computes one."""
        fields = {}
        for f in needs:
            fields[f] = get(f)
            self.theta_computed[f] = self.theta_computed.get(f, 0) + 1
        return Theta(n, fields)

    def _vertex_field(self, f, sel, depth, p, frame, d, tri, u, v, mat, shape, ps, flags_in=None):
        """Theta field ``f`` at rows ``sel`` of a wavefront's BSDF hits (:func:`theta_field`);
        ``flags_in`` : the path state before these vertices' own update (default ``ps.flags``)."""
        flags = ps.flags if flags_in is None else flags_in
        occ = None
        if f == "occurrence":
            occ = np.zeros(len(mat), np.int64)
            occ[sel] = ps.occ[sel, mat[sel]]
        wo = -d if f == "wo" else None
        return theta_field(f, self.scene, sel, depth, p, frame[:, 2] if f == "normal" else None, wo, tri, u, v, mat,
                           shape, flags, occ, ps.pixel)

    # -- samples --------------------------------------------------------------------------------
    def path_state(self, pixel: np.ndarray, key: np.ndarray) -> PathState:
        """Initial path state of camera paths through flat pixel indices ``pixel`` (n,)."""
        from .. import rng

        sc = self.scene
        n = len(pixel)
        ss = self.styleset
        flags = np.zeros(n, np.int64) if (ss.any_flags or "flags" in self.needs) else None
        occ = np.zeros((n, len(sc.materials.names)), np.int32) if "occurrence" in self.needs else None
        film = None
        if "pixel" in self.needs:
            film = np.stack([(pixel % sc.width) + rng.uniform(key, rng.DIM_FILM_X),
                             (pixel // sc.width) + rng.uniform(key, rng.DIM_FILM_Y)], axis=-1)
        return PathState(flags, occ, film)

    def trace_samples(self, flat: np.ndarray, spp: int, seed: int):
        st = self.stats
        n = len(flat)
        o, d, o32, d32, t32, key = self.camera_rays(flat, spp, seed)
        ps = self.path_state(flat // spp, key)
        self._aovs = (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.full(n, -1, dtype=np.int64))
        self._extra = {k: np.zeros(n) for k in self.film_extras}
        root = np.arange(n)
        L = self._subpaths(o, d, o32, d32, t32, key, root, 0, ps, np.ones((n, 3)),
                           np.ones(n), np.ones(n, bool), top=True)
        bad = ~np.all(np.isfinite(L), axis=1)
        if np.any(bad):
            st.nan_caught += int(bad.sum())
            L[bad] = 0.0
        return (L, *self._aovs, self._extra)

    def _subpaths(self, o, d, o32, d32, tmax32, key, root, depth, ps, beta, prev_pdf, prev_delta, eta=None,
                  top=False):
        """Radiance (n, 3) carried back to the start of n sub-paths that begin at ``depth``,
        ``beta`` included. Styled vertices branch (:meth:`_styled`); the rest continue here."""
        sc = self.scene
        st = self.stats
        ss = self.styleset
        integ = sc.integrator
        max_depth = depth_bound(integ)
        n = len(o)
        value = np.zeros((n, 3))
        slot = np.arange(n)
        # eta (n,): the relative IOR product so far (Russian roulette uses it), 1 for camera paths.
        eta = np.ones(n) if eta is None else eta
        n_em = len(sc.emitters)
        cam = sc.camera
        while len(slot) and depth < max_depth:
            if not self._may_style(ps):
                # Nothing on these paths can be styled: they are plain paths (branching 1).
                self._trace(o, d, o32, d32, tmax32, key, slot, value, self._aovs if top else self._no_aovs(n),
                            beta, eta, prev_pdf, prev_delta, depth, (self._extra["tree_nodes"], root))
                break
            with _Timer(st, "intersect"):
                hits = self.tracer.intersect(o32, d32, tmax32)
                st.rays["camera" if depth == 0 else "bounce"] += len(slot)
            count_em = not (integ.hide_emitters and depth == 0)
            with _Timer(st, "interaction"):
                p, ng, frame, wo_l, mat, shape, emit, le, w_b = K.interact_terms(
                    hits.tri, hits.u, hits.v, hits.t, d, prev_pdf, prev_delta, count_em, sc.geo,
                sc.lights, top and depth == 0, root,
                    Aovs(*self._aovs), sc.mat_albedo, cam.origin, cam.forward)
                hit = mat >= 0
                K.count_into(self._extra["tree_nodes"], root[hit])
                st.vertices += int(hit.sum())
                if sc.env is not None and count_em and not np.all(hit):
                    mi = np.nonzero(~hit)[0]
                    w = env_mis_weight(prev_pdf[mi], prev_delta[mi], n_em)
                    value[slot[mi]] += beta[mi] * sc.env.radiance * w[:, None]
                if ps.occ is not None:
                    hi = np.nonzero(hit)[0]
                    ps.occ[hi, mat[hi]] += 1
                sid = np.full(len(slot), -1, np.int64)
                if self._may_style(ps):
                    sid[hit] = ss.resolve(mat[hit], shape[hit], depth, None if ps.flags is None else ps.flags[hit])
                    for k, s in enumerate(ss.styles):
                        if s.is_identity and self.exact.n_at(depth) == 1:
                            sid[sid == k] = -1
                styled = np.nonzero(sid >= 0)[0]
                # Emission of unstyled vertices (only emitter hits carry any).
                plain_em = np.nonzero((emit >= 0) & (sid < 0))[0]
                value[slot[plain_em]] += beta[plain_em] * (w_b[plain_em, None] * le[plain_em])

            # Path state written here holds for the later vertices (children included); theta sees
            # the state before it (what earlier vertices wrote), as at emitter points and in records.
            flags_in = None
            if ps.flags is not None and ss.any_flags:
                flags_in = ps.flags.copy() if len(styled) else None
                ps.flags[hit] = ss.update_flags(mat[hit], shape[hit], ps.flags[hit])

            if len(styled):
                Ls = self._styled(styled, sid[styled], depth, p, ng, frame, wo_l, mat, shape, emit, le, w_b,
                                  d, hits, key, root, ps, flags_in)
                value[slot[styled]] += beta[styled] * Ls
            if depth + 1 >= max_depth:
                break
            mat_c = mat.copy()
            mat_c[styled] = -1  # styled vertices were handled by their children

            if n_em:
                self._nee(key, depth, p, ng, frame, wo_l, mat_c, beta, value, slot, root, ps)

            with _Timer(st, "bsdf_sampling"):
                o, d, beta, eta, prev_pdf, prev_delta, alive, _, _ = K.scatter(
                    key, depth, p, ng, frame, wo_l, mat_c, beta, eta, sc.mats,
                    depth + 1 >= integ.rr_depth, sc.extent)
            with _Timer(st, "compact"):
                keep = K.compact_index(alive)
                o, d, o32, d32, beta, eta, prev_pdf, prev_delta, slot, key = K.compact_paths(
                    keep, o, d, beta, eta, prev_pdf, prev_delta, slot, key)
                root = root[keep]
                ps = ps.take(keep)
                tmax32 = None
            depth += 1
        return value

    def _nee(self, key, depth, p, ng, frame, wo_l, mat, beta, value, slot, root, ps):
        """Light sampling at vertices with mat >= 0; adds fw * g_y(Le) to value[slot]."""
        sc = self.scene
        st = self.stats
        with _Timer(st, "light_sampling"):
            fw, le, ytri, y, so, sd, stmax, valid = K.light_terms(
                key, depth, p, ng, frame, wo_l, mat, beta, sc.mats, sc.lights, sc.geo, sc.extent)
            live = K.compact_index(valid)
            if len(live) and self.styleset.stylize_emitters and self._may_style(ps):
                le = self._stylize_emitted(live, le, ytri, y, sd, depth + 1, root, ps)
            so32, sd32, st32 = K.gather_rays(live, so, sd, stmax)
        with _Timer(st, "shadow"):
            if len(live):
                occ = self.tracer.occluded(so32, sd32, st32)
                st.rays["shadow"] += len(live)
                K.add_unoccluded_product(value, slot, live, occ, fw, le)

    def _stylize_emitted(self, live, le, ytri, y, sd, depth, root, ps):
        """g_y(Le(y)) for light samples on styled area emitters (y's style, theta at y)."""
        sc = self.scene
        ss = self.styleset
        area = live[ytri[live] >= 0]
        if not len(area):
            return le
        t = ytri[area]
        shape = sc.tri_shape[t].astype(np.int64)
        mat = sc.shape_material[shape]
        flags = None if ps.flags is None else ps.flags[area]
        sid = ss.resolve(mat, shape, depth, flags)
        le = le.copy()
        for k in np.unique(sid[sid >= 0]):
            g = np.nonzero(sid == k)[0]
            i = area[g]
            style = ss.styles[k]

            def get(f, g=g, i=i):
                # The emitter point as a vertex of its own (theta_field), reached along sd.
                if f in ("normal", "uv"):
                    b1, b2 = barycentrics(sc.tri_p, t[g], y[i])
                    if f == "uv":
                        return theta_field(f, sc, np.arange(len(g)), depth, None, None, None, t[g], b1, b2, None, None,
                                           None, None, None)
                    return K.shading_normals(t[g], b1, b2, np.ascontiguousarray(sd[i]), sc.geo)
                occ = ps.occ[i, mat[g]] + 1 if f == "occurrence" else None
                return theta_field(f, sc, np.arange(len(g)), depth, y[i], None, -sd[i], t[g], None, None, mat[g],
                                   shape[g], None if ps.flags is None else ps.flags[i], occ,
                                   None if ps.pixel is None else ps.pixel[i])

            th = self.theta(style.required_fields(), len(g), get)
            le[i] = style(le[i], th)
            if "style_evals" in self._extra:
                K.count_into(self._extra["style_evals"], root[i])
        return le

    def _styled(self, sel, sid, depth, p, ng, frame, wo_l, mat, shape, emit, le, w_b, d, hits, key, root, ps,
                flags_in=None):
        """L(v) - w_light g(Le) at styled vertices ``sel`` of the current wavefront, (m, 3)."""
        sc = self.scene
        integ = sc.integrator
        max_depth = depth_bound(integ)
        out = np.zeros((len(sel), 3))
        for k in np.unique(sid):
            gi = np.nonzero(sid == k)[0]
            v = sel[gi]
            style = self.styleset.styles[k]
            th = self.theta(style.required_fields(), len(v),
                            lambda f, v=v: self._vertex_field(f, v, depth, p, frame, d, hits.tri, hits.u, hits.v,
                                                              mat, shape, ps, flags_in))
            r = root[v]
            if depth + 1 >= max_depth:
                # No further bounce: I = Le exactly, one evaluation.
                Lv = style(le[v], th)
                K.count_into(self._extra["style_evals"], r)
            else:
                Lv = self._inner(k, style, v, th, depth, p, ng, frame, wo_l, mat, le, key, r, ps)
            # Light sampling already covers w_light c(Le) of emitters (control variate, c = g with
            # stylize_emitters, else the identity: the same c as light sampling's).
            em = emit[v] >= 0
            if np.any(em):
                ei = np.nonzero(em)[0]
                if self.styleset.stylize_emitters:
                    g_le = style(le[v[ei]], th.subset(ei))
                    K.count_into(self._extra["style_evals"], r[ei])
                else:
                    g_le = le[v[ei]]
                Lv[ei] -= (1.0 - w_b[v[ei]])[:, None] * g_le
            out[gi] = Lv
        return out

    def _one_bounce(self, keys, depth, verts, x, root, ps, rr_active):
        """Light sampling into ``x`` and one BSDF sample from gathered vertices (throughput 1).

        verts = (p, ng, frame, wo_local, material) of m vertices ; x : (m, 3) accumulator ;
        returns the live continuation (o, d, o32, d32, beta, prev_pdf, prev_delta, rows of x, keys,
        kept indices, eta) or None when every sample died."""
        sc = self.scene
        pa, nga, fra, woa, mat_a = verts
        m = len(pa)
        ones = np.ones((m, 3))
        if len(sc.emitters):
            self._nee(keys, depth, pa, nga, fra, woa, mat_a, ones, x, np.arange(m), root, ps)
        with _Timer(self.stats, "bsdf_sampling"):
            o, d, beta, eta, prev_pdf, prev_delta, alive, _, _ = K.scatter(
                keys, depth, pa, nga, fra, woa, mat_a, ones, np.ones(m), sc.mats, rr_active, sc.extent)
            keep = K.compact_index(alive)
        if not len(keep):
            return None
        o, d, o32, d32, beta, eta, prev_pdf, prev_delta, idx, kk = K.compact_paths(
            keep, o, d, beta, eta, prev_pdf, prev_delta, np.arange(m), keys)
        return o, d, o32, d32, beta, prev_pdf, prev_delta, idx, kk, keep, eta

    def _plain_children(self, vrows, child, salt, depth, p, ng, frame, wo_l, mat, le, key, roots, ps_a=None):
        """Estimates X (n, 3) of n children that are plain paths: child i starts at vertex
        ``vrows[i]`` of the wavefront (child index ``child[i]``, key salt ``salt``, tree root
        ``roots[i]``); plain paths need no path state (``ps_a`` is not read).

        Like the base tracer, the children are cut into parts that the worker threads trace to
        their end: first step (:func:`~nlnrc_style.kernels.path_kernels.child_bounce`), shadow rays,
        then :meth:`_trace_part`. Same result as gathering the vertices, :meth:`_one_bounce` and
        :meth:`_subpaths`, which the children of styled sub-paths still take."""
        sc = self.scene
        rr_active = depth + 1 >= sc.integrator.rr_depth
        counts = self._extra["tree_nodes"]
        n = len(vrows)
        x = np.empty((n, 3))
        # AOV sinks: paths below the camera vertex never write them.
        sinks = self._no_aovs(1)

        def part(ab):
            a, b = ab
            m = b - a
            st = RenderStats()
            # The part's path state (filled and compacted by child_bounce) and its shadow rays.
            paths, shadow = path_arrays(m), shadow_rays(m)
            xp = x[a:b]
            with _Timer(st, "tree_bounce"):
                n_alive, n_shadow = K.child_bounce(
                    vrows[a:b], child[a:b], salt, depth, rr_active, p, ng, frame, wo_l, mat, le, key, roots[a:b],
                    np.full(m, -1, np.int64), sc.lights, sc.geo, sc.mats, sc.extent, xp, paths, shadow)
            if n_shadow:
                with _Timer(st, "shadow"):
                    occ = self.tracer.occluded(shadow.so32[:n_shadow], shadow.sd32[:n_shadow], shadow.st32[:n_shadow],
                                               scratch_tmax=True, serial=True)
                    st.rays["shadow"] += n_shadow
                    K.add_unoccluded(xp, shadow.s_idx, occ, shadow.contrib)
            if n_alive:
                q = slice(0, n_alive)
                self._trace_part(paths.d[q], paths.o32[q], paths.d32[q], paths.key[q], paths.idx[q], paths.beta[q],
                                 paths.eta[q], paths.prev_pdf[q], paths.prev_delta[q], paths.root[q], None, xp, sinks,
                                 depth + 1, counts, st, owned=True, ref=paths.ref[q])
            return st.timings, st.rays, st.vertices

        self._run_parts(n, part)
        return x

    def _styled_children(self, vrows, child, salt, depth, p, ng, frame, wo_l, mat, le, key, roots, ps_a):
        """:meth:`_plain_children` for children whose sub-paths may be styled (the general route):
        gather their vertices, :meth:`_one_bounce`, then :meth:`_subpaths`; ``ps_a`` is their path
        state."""
        with _Timer(self.stats, "tree_gather"):
            pa, nga, fra, woa, mat_a, x, ka = K.gather_vertices(vrows, p, ng, frame, wo_l, mat, le, key)
            kj = K.child_keys(ka, child, salt)
        cont = self._one_bounce(kj, depth, (pa, nga, fra, woa, mat_a), x, roots, ps_a,
                                depth + 1 >= self.scene.integrator.rr_depth)
        if cont is not None:
            o, d, o32, d32, beta, prev_pdf, prev_delta, idx, kk, keep, eta = cont
            x[idx] += self._subpaths(o, d, o32, d32, None, kk, roots[keep], depth + 1, ps_a.take(keep), beta,
                                     prev_pdf, prev_delta, eta)
        return x

    def _inner(self, k, style, v, th, depth, p, ng, frame, wo_l, mat, le, key, r, ps):
        """Run the estimator of style k at vertices v: N_d children each.

        Child indices are taken in groups of G = batch_size // len(v) (at least 1), so each
        child wavefront has about ``batch_size`` rays; within a group the children are
        concatenated, and their samples are pushed to the online estimator in child order.
        Memory is bounded by the batch size whatever N_d is."""
        est = self.estimator(k, depth)
        state = est.begin(len(v), key[v])
        counts = est.counts(state)
        jmax = int(counts.max())
        group = max(1, self.batch_size // max(len(v), 1))
        psv = ps.take(v)
        # Children whose sub-paths can have no styled vertex are plain paths from their first step.
        plain = self.fuse_plain_children and not self._may_style(psv)
        for j0 in range(0, jmax, group):
            js = range(j0, min(j0 + group, jmax))
            acts = [np.nonzero(counts > j)[0] for j in js]
            rows = np.concatenate(acts)
            child = np.concatenate([np.full(len(a), j, np.int64) for a, j in zip(acts, js, strict=True)])
            children = self._plain_children if plain else self._styled_children
            x = children(v[rows], child, SALT_CHILD + depth, depth, p, ng, frame, wo_l, mat, le, key, r[rows],
                         None if plain else psv.take(rows))
            start = 0
            for a, j in zip(acts, js, strict=True):
                est.push(state, j, x[start:start + len(a)], a)
                start += len(a)
        Lv = est.finish(state, th)
        K.count_into(self._extra["style_evals"], r)
        if depth == 0:
            self._extra["inner_variance"][r] = inner_variance(state)
        return Lv

