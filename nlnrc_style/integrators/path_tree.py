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

from ..kernels import path_kernels as K
from ..kernels.bundles import aovs
from ..scene import UNBOUNDED_DEPTH  # noqa: F401  (re-exported for the cache and training)
from ..styles.base import luminance
from ..styles.estimators import inner_mean, inner_variance
from .base import Integrator, offset_camera
from .batch import PathBatch, PathState
from .plain_paths import PlainPaths
from .stats import Timer
from .styling import drop_rows, hold_style_parts
from .vertex import columns_for, hit_records
from .wavefronts import run_wavefronts, thread_attr

SALT_CHILD = 0x7EE
# Samples per chunk of the path tree's pipelined wavefront (PathTreeIntegrator.trace_samples).
PIPE_CHUNK = 1 << 14


def depth_bound(integrator) -> int:
    """The segment bound of ``integrator.max_depth`` (:attr:`IntegratorSettings.depth_bound`)."""
    return integrator.depth_bound


class TreeOutputs:
    """What one wavefront of camera samples writes besides radiance: first-hit AOVs
    (:class:`~nlnrc_style.kernels.bundles.Aovs`) and the per-sample counters ``extra``
    (tree_nodes, style_evals, inner_variance), one row per camera sample."""

    def __init__(self, n: int, extras):
        self.aov = aovs(n)
        self.extra = {k: np.zeros(n) for k in extras}


#: Film channels of the unstylized inner estimate at a styled camera vertex, the I that g is
#: applied to (exact: the mean of its N_d samples; cached: the cache's prediction or the gather's
#: mean): its RGB, the square of its luminance (for the pixel's variance of I) and the fraction of
#: the pixel's samples that had one (divide the others by it). Rough styled camera vertices only on
#: the cached side; 0 elsewhere.
INNER_I_AOVS = ("inner_I_r", "inner_I_g", "inner_I_b", "inner_I_lum2", "inner_I_w")


def write_inner_i(extra: dict, roots: np.ndarray, I: np.ndarray) -> None:
    """Write :data:`INNER_I_AOVS` of the camera samples ``roots`` (m,) from their I (m, 3)."""
    for c, name in enumerate(INNER_I_AOVS[:3]):
        extra[name][roots] = I[:, c]
    extra["inner_I_lum2"][roots] = luminance(I) ** 2
    extra["inner_I_w"][roots] = 1.0


#: Film channels of image-space tone: how each sample's first styled vertex with a lifted
#: coordinate was inverted (closed form, MLS, a fallback: fractions of the pixel's samples),
#: whether the fit extrapolated, and the coordinate (pixels; 0 where no vertex was lifted).
TONE_AOVS = ("tone_closed_form", "tone_mls", "tone_fallback", "tone_extrapolated", "tone_s_x", "tone_s_y")


def tone_aovs(extra: dict, roots: np.ndarray, rec) -> None:
    """Write :data:`TONE_AOVS` for the samples ``roots`` (m,) whose first lifted vertex are the
    records ``rec`` (rows whose sample already has one are skipped)."""
    from ..kernels.tone_fit import CLOSED_FORM, MLS_MIXED

    first = (extra["tone_closed_form"][roots] + extra["tone_mls"][roots] + extra["tone_fallback"][roots]) == 0
    r, m = roots[first], rec.lift_method[first]
    r, keep = np.unique(r, return_index=True)
    m = m[keep]
    extra["tone_closed_form"][r] = m == CLOSED_FORM
    extra["tone_mls"][r] = m <= MLS_MIXED
    extra["tone_fallback"][r] = (m > MLS_MIXED) & (m != CLOSED_FORM)
    extra["tone_extrapolated"][r] = rec.lift_extrapolated[first][keep]
    extra["tone_s_x"][r] = rec.lifted_s[first][keep, 0]
    extra["tone_s_y"][r] = rec.lifted_s[first][keep, 1]


class PathTreeIntegrator(Integrator):
    """Exact SRE renderer.

    Parameters
    ----------
    scene : Scene
    tracer : EmbreeTracer or NumpyTracer
    styles : StyleSet
    exact : ExactConfig (estimator, inner samples per depth)

    Holds its parts: the styles (:class:`~.styling.StyleEval`), the vertex stages
    (:class:`~.engine.VertexStep`), the fused route (:class:`~.plain_paths.PlainPaths`) and the
    per-path blocks (``blocks``, None unless a block is declared).
    """

    film_extras = ("tree_nodes", "style_evals", "inner_variance", *INNER_I_AOVS)
    #: Children whose sub-paths cannot be styled are traced like the base tracer's paths, in
    #: parts on the workers (:meth:`PlainPaths.children`); False sends them the general way (tests
    #: compare the two).
    fuse_plain_children: bool = True
    #: A wavefront thread traces whole wavefronts with its own blocks, stats and workers
    #: (:mod:`.wavefronts`); elsewhere these are the integrator's own.
    blocks = thread_attr("blocks")
    stats = thread_attr("stats")
    workers = thread_attr("workers")

    def __init__(self, scene, tracer, styles, exact, batch_size: int | None = None):
        super().__init__(scene, tracer, batch_size)
        hold_style_parts(self, scene, styles, exact)
        self.plain = PlainPaths(self)
        if "lifted_s" in self.needs:
            self.film_extras = self.film_extras + TONE_AOVS

    @property
    def theta_computed(self) -> dict[str, int]:
        return self.styling.theta_computed

    def estimator(self, k: int, depth: int):
        return self.styling.estimator(k, depth)

    def path_state(self, pixel: np.ndarray, key: np.ndarray) -> PathState:
        return self.styling.path_state(pixel, key)

    # -- samples --------------------------------------------------------------------------------
    def _fill(self, film, total: int, spp: int, seed: int, progress) -> None:
        """With auxiliary frames (feature lines), several workers and more than one wavefront,
        whole wavefronts go to the worker threads (:func:`.wavefronts.run_wavefronts`: the same
        image); otherwise one wavefront at a time, each pipelined over the workers."""
        step = max(film.block, (self.batch_size // film.block) * film.block)
        if self.blocks is None or self.workers.n <= 1 or total <= step or "lifted_s" in self.needs:
            return super()._fill(film, total, spp, seed, progress)
        run_wavefronts(self, film, total, step, spp, seed, progress)

    def trace_samples(self, flat: np.ndarray, spp: int, seed: int):
        """Per-sample radiance, AOVs and counters of the flat sample indices ``flat``.

        With several workers the wavefront is a pipeline of chunks of at most ``PIPE_CHUNK``
        samples (the first a quarter of that, so the workers start early): the main thread runs
        a chunk's camera vertex and hands the children of its styled vertices to the workers
        without waiting, then finishes the previous chunk's estimators (whose children the
        workers traced first) and goes on to the next chunk while they trace."""
        n = len(flat)
        cuts = [0] + list(range(PIPE_CHUNK // 4, n, PIPE_CHUNK)) + [n]
        chunks = [(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]
        if self.workers.n <= 1 or len(chunks) < 2 or self.blocks is not None:
            chunks = [(0, n)]
        outs, Ls = [], []

        def complete(res):
            value, pending = res if isinstance(res, tuple) else (res, [])
            for slot, beta, finish in pending:
                value[slot] += beta * finish()
            Ls.append(value)

        started = None
        for a, b in chunks:
            rays = self.camera_rays(flat[a:b], spp, seed)
            batch = PathBatch.start(rays, self.path_state(flat[a:b] // spp, rays[5]))
            if self.blocks is not None:
                self.blocks.start(batch, offset_camera(self.scene, flat[a:b], spp, seed, self.stats))
            out = TreeOutputs(b - a, self.film_extras)
            res = self._subpaths(batch, out, top=True, defer=len(chunks) > 1)
            outs.append(out)
            if started is not None:
                complete(started)
            started = res
        complete(started)
        L = np.concatenate(Ls) if len(Ls) > 1 else Ls[0]
        if len(outs) == 1:
            out = outs[0]
            return (self.finish(L), *out.aov, out.extra)
        aov = tuple(np.concatenate([o.aov[j] for o in outs]) for j in range(4))
        extra = {k: np.concatenate([o.extra[k] for o in outs]) for k in self.film_extras}
        return (self.finish(L), *aov, extra)

    def _subpaths(self, batch: PathBatch, out: TreeOutputs, top: bool = False, defer: bool = False):
        """Radiance (n, 3) carried back to the start of the n sub-paths of ``batch``, their beta
        included; the camera wavefront's AOVs and counters go to ``out``. Styled vertices branch
        (:meth:`_styled`); the rest continue here.

        With ``defer`` the styled vertices of the first depth do not wait for their children:
        returns (radiance so far, [(rows, beta, finish)]) and ``finish()`` gives what adds
        ``beta`` times to those rows."""
        pending = []
        sc = self.scene
        ss = self.styleset
        integ = sc.integrator
        step, styling = self.step, self.styling
        max_depth = integ.depth_bound
        value = np.zeros((len(batch), 3))
        batch = batch.with_slot(np.arange(len(batch)))
        nodes = out.extra["tree_nodes"]
        while len(batch) and batch.depth < max_depth:
            depth = batch.depth
            if not styling.may_style(batch.state, depth):
                # Nothing on these paths can be styled: they are plain paths (branching 1).
                self.plain.trace(batch, value, out.aov if top else None, nodes)
                break
            if self.blocks is not None:
                self.blocks.observe("general", batch.ref, batch.root, depth)
            count_em = not (integ.hide_emitters and depth == 0)
            v = step.arrive(batch, count_em, out.aov if top and depth == 0 else None)
            with Timer(self.stats, "interaction"):
                hit = v.mat >= 0
                hi = np.nonzero(hit)[0]
                K.count_into(nodes, batch.root[hit])
                self.stats.vertices += len(hi)
                if self.blocks is not None:
                    self.blocks.at_vertices(batch, hi, v)
                ended = styling.run_tests(batch, v, hi, batch.state.flags) if ss.tests else None
                esc = step.escaped(batch, v, count_em)
                if ended is not None:
                    # Paths a vertex test ended return its colour; the vertex neither emits, nor
                    # branches, nor goes on (nor, at a miss, brings the environment's light). A
                    # scale applies to all the vertex adds.
                    e, radiance, scale = ended
                    value[batch.slot[e]] += batch.beta[e] * radiance
                    hit[e] = False
                    if esc is not None:
                        esc = drop_rows(esc, e)
                    if scale is not None:
                        batch.beta = batch.beta * scale
                if esc is not None:
                    value[batch.slot[esc[0]]] += esc[1]
                sid = np.full(len(batch), -1, np.int64)
                if styling.may_style(batch.state):
                    flags = batch.state.flags
                    sid[hit] = ss.resolve(v.mat[hit], v.shape[hit], depth, None if flags is None else flags[hit])
                    for k, s in enumerate(ss.styles):
                        if s.is_identity and self.exact.n_at(depth) == 1:
                            sid[sid == k] = -1
                styled = np.nonzero(sid >= 0)[0]
                # Emission of unstyled vertices (only emitter hits carry any).
                plain_em = np.nonzero((v.emit >= 0) & (sid < 0) & hit)[0]
                value[batch.slot[plain_em]] += batch.beta[plain_em] * (v.w_b[plain_em, None] * v.le[plain_em])

            # Path state written here holds for the later vertices (children included); theta sees
            # the state before it (what earlier vertices wrote), as at emitter points and in records.
            flags_in = None
            state = batch.state
            if state.flags is not None and ss.any_flags:
                flags_in = state.flags.copy() if len(styled) else None
                state.flags[hit] = ss.update_flags(v.mat[hit], v.shape[hit], state.flags[hit])

            if len(styled) and defer and not pending:
                finish = self._styled(batch, v, styled, sid[styled], out, flags_in, defer=True)
                pending.append((batch.slot[styled], batch.beta[styled], finish))
            elif len(styled):
                Ls = self._styled(batch, v, styled, sid[styled], out, flags_in)
                value[batch.slot[styled]] += batch.beta[styled] * Ls
            if depth + 1 >= max_depth:
                break
            mat_c = np.where(hit, v.mat, -1)
            mat_c[styled] = -1  # styled vertices were handled by their children
            if mat_c.max() < 0:
                # Nothing goes on here (all styled or missed): skip the empty light and BSDF
                # kernels, which cost a thread round each while the workers trace the children.
                break
            step.light(batch, v, mat_c, batch.beta, value, batch.slot, counts=out.extra["style_evals"])
            batch = step.scatter(batch, v, mat_c, batch.beta, depth + 1 >= integ.rr_depth)
        return (value, pending) if defer else value

    def _styled(self, batch: PathBatch, v, sel, sid, out: TreeOutputs, flags_in=None, defer: bool = False):
        """L(v) - w_light g(Le) at styled vertices ``sel`` of the current wavefront, (m, 3); with
        ``defer``, a function that returns it once the children are in (:meth:`_inner`)."""
        styling, extra = self.styling, out.extra
        Ls = np.zeros((len(sel), 3))
        last = v.depth + 1 >= self.scene.integrator.depth_bound
        finishers = []
        for k in np.unique(sid):
            gi = np.nonzero(sid == k)[0]
            rows = sel[gi]
            style = self.styleset.styles[k]
            rec = hit_records(self.scene, v, rows, batch.state, columns_for(style.required_fields()), flags_in,
                              self.styling.tone_lifter)
            th = styling.theta(style, rec)
            r = batch.root[rows]
            if rec.lifted_s is not None and "tone_mls" in extra:
                tone_aovs(extra, r, rec)
            if last:
                # No further bounce: I = Le exactly, one evaluation.
                Lv = style(v.le[rows], th)
                K.count_into(extra["style_evals"], r)
            else:
                Lv = self._inner(k, batch, v, rows, th, out, defer)

            def complete(Lv, gi=gi, rows=rows, style=style, th=th, r=r):
                # Light sampling already covers w_light c(Le) of emitters (control variate, c = g
                # with stylize_emitters, else the identity: the same c as light sampling's).
                em = v.emit[rows] >= 0
                if np.any(em):
                    ei = np.nonzero(em)[0]
                    if self.styleset.stylize_emitters:
                        g_le = style(v.le[rows[ei]], th.subset(ei))
                        K.count_into(extra["style_evals"], r[ei])
                    else:
                        g_le = v.le[rows[ei]]
                    Lv[ei] -= (1.0 - v.w_b[rows[ei]])[:, None] * g_le
                Ls[gi] = Lv

            if callable(Lv):
                finishers.append((Lv, complete))
            else:
                complete(Lv)
        if not defer:
            return Ls

        def finish():
            for fin, complete in finishers:
                complete(fin())
            return Ls

        return finish

    def _inner(self, k, batch: PathBatch, v, rows, th, out: TreeOutputs, defer: bool = False):
        """The estimator of style k at the vertices ``rows`` of ``batch``: N_d children each,
        child j of vertex i with key child_key(key_i, j, SALT_CHILD + depth). With ``defer``,
        plain children that fit in one group are handed to the workers and a function that
        finishes the estimate is returned."""
        depth = v.depth
        r = batch.root[rows]
        refs = batch.ref[rows]
        state = batch.state.take(rows)
        # Children whose sub-paths can have no styled vertex are plain paths from their first step.
        plain = self.fuse_plain_children and not self.styling.may_style(state, depth + 1)
        salt = SALT_CHILD + depth
        counts = out.extra["tree_nodes"]

        def samples(a, child, later=False):
            if plain:
                return self.plain.children(v, batch.key, rows[a], child, salt, r[a], refs[a], counts, wait=not later)
            return self._children(v, batch.key, rows[a], child, salt, r[a], refs[a], state.take(a), out)

        def done(Lv, est_state):
            K.count_into(out.extra["style_evals"], r)
            if depth == 0:
                out.extra["inner_variance"][r] = inner_variance(est_state)
                write_inner_i(out.extra, r, inner_mean(est_state))
            return Lv

        res = self.styling.run_estimator(k, depth, batch.key[rows], self.batch_size, samples, th, defer)
        if callable(res):
            return lambda: done(*res())
        return done(*res)

    def _children(self, v, vkeys, vrows, child, salt, roots, refs, state, out: TreeOutputs) -> np.ndarray:
        """Estimates X (n, 3) of n children whose sub-paths may be styled (the general route):
        X = Le + light sampling + beta L(sub-path), from :meth:`VertexStep.branch`."""
        x = v.le[vrows].copy()
        nxt = self.step.branch(v, vkeys, vrows, x, roots, state, v.depth + 1 >= self.scene.integrator.rr_depth,
                               child, salt, refs, counts=out.extra["style_evals"])
        if nxt is not None:
            x[nxt.slot] += self._subpaths(nxt, out)
        return x
