"""Styles at vertices, shared by the exact and the cached integrators (held, not inherited).

:class:`StyleEval` resolves which style a vertex gets, builds its theta from
:class:`~.vertex.VertexRecords`, applies styles, stylizes emitter radiance that light sampling
brings (NL-NRC's rule) and keeps the inner-sample estimators of the SRE.
"""

from __future__ import annotations

import numpy as np

from .. import rng
from ..errors import ConfigError
from ..interaction import env_mis_weight
from ..kernels import path_kernels as K
from ..kernels.rng_kernels import uniform_matrix
from ..styles.estimators import Chebyshev, Direct, PowerSeries
from ..tone.lift import initial_state
from .batch import PathState
from .vertex import columns_for, emitter_records, hit_records

SALT_TEST = 0x7E57
# Samples per wavefront when vertex tests read auxiliary frames: a frame is (1 + n_aux) x width
# floats per vertex (width 21 with every field; 11 for depth and normal lines at the camera
# vertex, lines.layout.Layout.for_lines), so 2^15 samples keep a depth's frames near 50-95 MB. The
# Cornell box with two line types (256x256, 16 spp, a fresh process, full frames): 7.6 s at 2^13,
# 5.9 s at 2^15.
AUX_BATCH = 1 << 15


def hold_style_parts(owner, scene, styles, exact) -> None:
    """Give integrator ``owner`` the parts every styled integrator holds: ``styling`` (a
    :class:`StyleEval`), ``styleset``, ``exact``, ``needs`` (theta fields its styles read),
    ``step`` (its :class:`~.engine.VertexStep`) and ``blocks`` (per-path blocks: the auxiliary
    frames of feature lines when a vertex test reads ``aux_frame``, else None)."""
    from .engine import VertexStep

    owner.styling = StyleEval(scene, styles, exact)
    owner.styleset = styles
    owner.exact = exact
    owner.needs = owner.styling.needs
    owner.step = VertexStep(owner, owner.styling.stylize_light)
    owner.blocks = None
    readers = [styles.styles[k] for k, _, _ in styles.tests if "aux_frame" in styles.styles[k].required_fields()]
    if readers:
        from ..lines.setup import aux_blocks

        owner.blocks = aux_blocks(owner, readers)
        if hasattr(owner, "batch_size"):
            owner.batch_size = min(owner.batch_size, AUX_BATCH)
    owner.styling.blocks = owner.blocks


def drop_rows(esc, rows: np.ndarray):
    """(rows, radiance) of escaped light (VertexStep.escaped) without the rows ``rows``; None when
    none is left."""
    keep = ~np.isin(esc[0], rows)
    return (esc[0][keep], esc[1][keep]) if keep.any() else None


class StyleEval:
    """Parameters
    ----------
    scene : Scene
    styles : StyleSet
    exact : ExactConfig (estimator, inner samples per depth)
    """

    def __init__(self, scene, styles, exact):
        self.scene = scene
        self.styleset = styles
        self.exact = exact
        self.needs = styles.needs()
        #: The integrator's per-path blocks (set by hold_style_parts): auxiliary frames for tests.
        self.blocks = None
        self.test_depth = max((styles.styles[k].max_depth for k, _, _ in styles.tests), default=-1)
        self.tests_at_misses = any(styles.styles[k].at_misses for k, _, _ in styles.tests)
        #: Theta fields built so far (field -> number of builds), for tests and reports.
        self.theta_computed: dict[str, int] = {}
        self._estimators: dict = {}
        self._lift = None
        for s in styles.styles:
            if exact.estimator != "direct" and not s.channelwise:
                raise ConfigError(f"estimator {exact.estimator!r} needs a per-channel style; "
                                  f"{s.label!r} ({s.name}) works with 'direct' only", "exact.estimator")

    # -- which style, and theta --------------------------------------------------------------
    def may_style(self, state: PathState, depth: int = 0) -> bool:
        """False when no vertex of these paths, from ``depth`` on, can be styled: no vertex test
        that fires at ``depth`` or deeper (:attr:`Style.max_depth`), and no material style or every
        path disabled with no binding that could enable it again (``then: enable`` / ``then:
        switch``). This is the rule by which the fused routes (plain parts, streamed children) are
        taken: they run no style and no test, so a vertex test keeps the paths on the general
        route down to the deepest depth it can fire at, and a scene without one loses nothing."""
        ss = self.styleset
        if ss.tests and depth <= self.test_depth:
            return True
        if not ss.active:
            return False
        return state.flags is None or ss.can_reenable or bool(np.any(state.flags != -1))

    def resolve(self, mat, shape, depth: int, flags) -> np.ndarray:
        """Style index (n,) of vertices (-1: unstyled)."""
        ss = self.styleset
        if not ss.active:
            return np.full(len(mat), -1, np.int64)
        return ss.resolve(mat, shape, depth, flags)

    def theta(self, style, rec):
        """Theta of ``style`` at records ``rec`` (its declared fields only)."""
        need = style.required_fields()
        for f in need:
            self.theta_computed[f] = self.theta_computed.get(f, 0) + 1
        return rec.theta(need)

    @property
    def tone_lifter(self):
        """The run's :class:`~nlnrc_style.tone.lift.Lifter` when a style reads ``lifted_s`` (None
        otherwise; built on first use, after the anchor prepass has run)."""
        return self.lifter if "lifted_s" in self.needs else None

    @property
    def lifter(self):
        if self._lift is None:
            self._lift = self.styleset.lifter()
        return self._lift

    @property
    def theta_columns(self) -> frozenset[str]:
        """Record columns the scene's styles read."""
        return columns_for(self.needs)

    def path_state(self, pixel: np.ndarray, key: np.ndarray) -> PathState:
        """Initial path state of camera paths through flat pixel indices ``pixel`` (n,)."""
        sc = self.scene
        n = len(pixel)
        ss = self.styleset
        flags = np.zeros(n, np.int64) if (ss.any_flags or "flags" in self.needs) else None
        occ = np.zeros((n, len(sc.materials.names)), np.int32) if "occurrence" in self.needs else None
        film = tone = None
        if "lifted_s" in self.needs:
            tone = initial_state(n)
        if "pixel" in self.needs or tone is not None:
            film = sc.camera.film_points(pixel, rng.uniform(key, rng.DIM_FILM_X), rng.uniform(key, rng.DIM_FILM_Y))
        return PathState(flags, occ, film, tone)

    # -- vertex tests ---------------------------------------------------------------------------
    def run_tests(self, batch, v, rows: np.ndarray, flags=None):
        """The vertex tests at the hit rows ``rows`` of ``batch`` (interactions ``v``), in order
        (:attr:`StyleSet.tests`: bound tests, then global ones, each by priority), before the
        vertices branch. Global tests with :attr:`Style.at_misses` also run at the rows whose ray
        left the scene.

        Returns None when no test fired, else (ended rows (m,), the radiance (m, 3) each returns:
        its colour minus the emission its parent's light sampling covered, scale (n, 3) or None:
        the factor on the throughput of the paths that go on, for the caller to apply). An ended
        row can be a miss: the caller adds no environment light there. ``flags`` : the path
        state before these vertices' own update (theta's ``flags``). Test k reads its uniforms
        from child stream (depth, SALT_TEST + k) of the path key."""
        if batch.depth > self.test_depth:
            return None
        ended = np.zeros(len(batch), bool)
        colour = np.zeros((len(batch), 3))
        scale = None
        misses = np.nonzero(v.mat < 0)[0] if self.tests_at_misses else rows[:0]
        for k, mat_mask, shape_mask in self.styleset.tests:
            style = self.styleset.styles[k]
            if batch.depth > style.max_depth:
                continue
            r = rows[~ended[rows]]
            r = r[mat_mask[v.mat[r]] | shape_mask[v.shape[r]]]
            if style.at_misses and mat_mask.all() and len(misses):
                r = np.concatenate([r, misses[~ended[misses]]])
            if not len(r):
                continue
            rec = self._test_records(style, batch, v, r, flags)
            keys = rng.child_key(batch.key[r], v.depth, salt=SALT_TEST + k)
            u = uniform_matrix(keys, style.n_random)
            res = style.test(self.theta(style, rec), u)
            end = np.asarray(res.end, bool)
            ended[r[end]] = True
            colour[r[end]] = np.asarray(res.colour)[end]
            if res.scale is not None:
                scale = np.ones((len(batch), 3)) if scale is None else scale
                scale[r[~end]] *= np.asarray(res.scale)[~end]
        e = np.nonzero(ended)[0]
        if not len(e) and scale is None:
            return None
        return e, colour[e] - self._ended_cv(batch, v, e, flags), scale

    def _test_records(self, style, batch, v, r, flags):
        """Records of the rows ``r`` (hits and, for tests at misses, misses) for test ``style``:
        its columns, and the auxiliary frames when it reads them."""
        cols = columns_for(style.required_fields())
        hit = v.mat[r] >= 0
        if hit.all():
            rec = hit_records(self.scene, v, r, batch.state, cols, flags, self.tone_lifter)
        else:
            # Misses have no surface: only the columns that exist there.
            rec = hit_records(self.scene, v, r, batch.state, cols & {"depth", "flags", "pixel"}, flags)
        if "aux" in cols:
            rec.aux = self.blocks.spec.view(batch.ref[r])
        return rec

    def _ended_cv(self, batch, v, e, flags) -> np.ndarray:
        """(1 - w_bsdf) c(Le) (m, 3) at ended vertices ``e`` that emit (0 elsewhere): light
        sampling at their parents covered it (the control-variate convention), so a path that a
        test ends there returns its colour minus it, as a styled vertex returns L - w_light c(Le).
        An ended miss likewise returns its colour minus the environment light sampling covered."""
        out = np.zeros((len(e), 3))
        sc = self.scene
        miss = np.nonzero(v.mat[e] < 0)[0]
        if len(miss) and sc.env is not None and not (sc.integrator.hide_emitters and batch.depth == 0):
            r = e[miss]
            d = v.d[r]
            w = env_mis_weight(batch.prev_pdf[r], batch.prev_delta[r], len(sc.emitters), sc.env, d)
            out[miss] = (1.0 - w)[:, None] * sc.env.eval(d)
        em = np.nonzero(v.emit[e] >= 0)[0]
        if len(em):
            r = e[em]
            rec = hit_records(self.scene, v, r, batch.state, self.theta_columns, flags, self.tone_lifter)
            sid = self.resolve(v.mat[r], v.shape[r], v.depth, None if flags is None else flags[r])
            out[em] = (1.0 - v.w_b[r])[:, None] * self.cv_emission(sid, v.le[r], rec)
        return out

    # -- applying styles -----------------------------------------------------------------------
    def apply(self, style: np.ndarray, I: np.ndarray, rec) -> np.ndarray:
        """g(I; theta) per vertex, style index ``style`` (n,); unstyled rows unchanged. I : (n, 3)."""
        out = I.copy()
        for k in np.unique(style[style >= 0]):
            g = np.nonzero(style == k)[0]
            s = self.styleset.styles[k]
            out[g] = s(I[g], self.theta(s, rec.take(g)))
        return out

    def cv_emission(self, style: np.ndarray, le: np.ndarray, rec) -> np.ndarray:
        """c(Le) of the control-variate term: what light sampling returns for this emission, g(Le)
        with ``stylize_emitters`` (NL-NRC) and Le without (the path tree's rule)."""
        return self.apply(style, le, rec) if self.styleset.stylize_emitters else le

    def stylize_light(self, batch, live, le, ytri, y, sd, counts=None, origin=None) -> np.ndarray:
        """g_y(Le(y)) for the light samples ``live`` of ``batch`` that reached styled area
        emitters (y's style with theta at y, a vertex one depth below the batch's); ``counts``
        (per tree root) counts the evaluations; ``origin`` (n, 3) the batch's vertex positions
        (for ``lifted_s``)."""
        if not (self.styleset.stylize_emitters and self.may_style(batch.state)):
            return le
        sc = self.scene
        area = live[ytri[live] >= 0]
        if not len(area):
            return le
        t = ytri[area]
        shape = sc.tri_shape[t].astype(np.int64)
        mat = sc.shape_material[shape]
        flags = batch.state.flags
        sid = self.styleset.resolve(mat, shape, batch.depth + 1, None if flags is None else flags[area])
        le = le.copy()
        for k in np.unique(sid[sid >= 0]):
            g = np.nonzero(sid == k)[0]
            i = area[g]
            style = self.styleset.styles[k]
            rec = emitter_records(sc, batch.depth + 1, t[g], y[i], sd[i], batch.state, i,
                                  columns_for(style.required_fields()),
                                  origin=None if origin is None else origin[i], lifter=self.tone_lifter)
            le[i] = style(le[i], self.theta(style, rec))
            if counts is not None:
                K.count_into(counts, batch.root[i])
        return le

    # -- inner-sample estimators ---------------------------------------------------------------
    def estimator(self, k: int, depth: int):
        """The estimator of g_k(I) at ``depth`` (N_d inner samples, ``exact.estimator``)."""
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
                    raise ConfigError(f"power_series needs a style with Taylor coefficients (gamma); got "
                                      f"{style.name!r}", "exact.estimator")
                c = e.power_series
                est = PowerSeries(style.taylor_at(depth), c.q, c.oversample, c.pilot, c.floor, radius=c.radius,
                                  fallback=style.scalar_at(depth))
            self._estimators[key] = est
        return self._estimators[key]

    def run_estimator(self, k: int, depth: int, v_keys: np.ndarray, batch_size: int, samples, theta,
                      defer: bool = False):
        """Estimate g_k(I) at m vertices from their N_d inner samples.

        ``samples(rows, child)`` returns the samples X (len(rows), 3) of the vertices ``rows`` for
        child indices ``child``; child indices go in groups of about ``batch_size`` samples, pushed
        to the online estimator in child order, so memory is bounded whatever N_d is. ``v_keys``
        (m,) seed the estimator's own randomness. Returns (L (m, 3), estimator state).

        With ``defer``, when all the samples fit in one group, ``samples(rows, child, True)`` may
        return (x, done) with x complete after ``done()`` (its work under way on the workers),
        and this returns ``finish()`` -> (L, state) instead; otherwise it works as without."""
        est = self.estimator(k, depth)
        m = len(v_keys)
        state = est.begin(m, v_keys)
        counts = est.counts(state)
        jmax = int(counts.max())
        group = max(1, batch_size // max(m, 1))

        def plan(js):
            acts = [np.nonzero(counts > j)[0] for j in js]
            child = np.concatenate([np.full(len(a), j, np.int64) for a, j in zip(acts, js, strict=True)])
            return acts, np.concatenate(acts), child

        def push(js, acts, x):
            start = 0
            for a, j in zip(acts, js, strict=True):
                est.push(state, j, x[start:start + len(a)], a)
                start += len(a)

        if defer and jmax <= group:
            js = range(jmax)
            acts, rows, child = plan(js)
            res = samples(rows, child, True)
            x, done = res if isinstance(res, tuple) else (res, None)

            def finish():
                if done is not None:
                    done()
                push(js, acts, x)
                return est.finish(state, theta), state

            return finish
        for j0 in range(0, jmax, group):
            js = range(j0, min(j0 + group, jmax))
            acts, rows, child = plan(js)
            push(js, acts, samples(rows, child))
        return est.finish(state, theta), state
