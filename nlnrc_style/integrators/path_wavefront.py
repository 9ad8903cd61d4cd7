"""Wavefront unidirectional path tracer (Mitsuba's ``path``): NEE + BSDF sampling with MIS.

One iteration of the loop advances every live path by one vertex, in named stages over
compacted arrays: ``camera`` -> (``intersect`` -> ``shade`` (interaction, emission, light sampling, BSDF sampling
and Russian roulette, fused in one compiled kernel that also compacts the surviving paths) -> ``shadow``) per
depth. The wavefront is cut into parts that worker threads trace to their end independently; a
render streams parts to the workers and adds them to the ``film`` in sample order. ``max_depth`` counts path
segments (1 = emitters seen directly); Russian roulette starts when the path has ``rr_depth``
segments, survival ``min(max(beta) * eta^2, 0.95)``. Random numbers come from
:mod:`nlnrc_style.rng` keyed by (seed, pixel, sample, dimension).
"""

from __future__ import annotations

import threading
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .. import rng
from ..film import Film
from ..kernels import path_kernels as K
from ..kernels import serial_kernels
from ..kernels.bundles import Aovs, PathArrays, RawHits, shadow_rays
from .stats import RenderStats, Timer

# Samples per wavefront of the integrators that keep per-vertex state (path tree, cache); the plain
# tracer streams parts instead (see PathTracer._render_parts).
DEFAULT_BATCH = 1 << 18
# Rows of the wavefront that one worker thread traces to the end. On the benchmark's Cornell box,
# with parts streamed to the workers, 8k / 16k / 32k / 64k-row parts took 2.24 / 2.14 / 2.10 /
# 2.14 s (alternating, best of 4 each): smaller parts pay more per-call overhead, larger ones
# leave the cache.
PART = 1 << 15


class PathTracer:
    """Render a scene with the wavefront path tracer.

    Parameters
    ----------
    scene : Scene
    tracer : EmbreeTracer or NumpyTracer
    batch_size : int, samples per wavefront (rounded down to whole film blocks); the plain tracer
        streams parts of at most ``min(PART, batch_size)`` samples

    Paths are traced by ``tracer.threads`` worker threads (1 when the tracer has no ``threads``).
    """

    #: Extra per-sample AOVs that :meth:`trace_samples` returns (a dict) after the standard five.
    film_extras: tuple[str, ...] = ()
    #: The render streams parts of camera paths to the workers (:meth:`_render_parts`); integrators
    #: that keep per-vertex state of a whole wavefront render batch by batch through ``trace_samples``.
    streams_parts: bool = True

    def __init__(self, scene, tracer, batch_size: int | None = None):
        self.scene = scene
        self.tracer = tracer
        self.batch_size = batch_size or self.default_batch()
        self.workers = getattr(tracer, "threads", 1)
        self._pool = None
        self._lock = threading.Lock()

    def default_batch(self) -> int:
        """Samples per wavefront when none is given (the plain tracer: per part)."""
        return PART

    # -- public ---------------------------------------------------------------------------
    def warm_up(self) -> float:
        """Load / compile the kernels on a few samples (not counted in a render). Returns seconds."""
        t0 = time.perf_counter()
        self.stats = RenderStats()
        # A few pixels spread over the image, so every stage (and every kernel) runs once.
        n_pix = self.scene.width * self.scene.height
        self.trace_samples(np.unique(np.linspace(0, n_pix - 1, min(64, n_pix)).astype(np.int64)), 1, 0)
        return time.perf_counter() - t0

    def render(self, spp: int, seed: int = 0, progress=None, stats: RenderStats | None = None) -> Film:
        """Render ``spp`` samples per pixel. ``progress(n)`` is called with the number of samples
        done as they are. Ctrl-C stops after the current stage (or part) and keeps the film so
        far (``stats.interrupted``)."""
        sc = self.scene
        film = Film(sc.width, sc.height, spp, self.film_extras)
        stats = stats if stats is not None else RenderStats()
        self.stats = stats
        total = sc.width * sc.height * spp
        try:
            if self.streams_parts:
                self._render_parts(film, total, spp, seed, progress)
            else:
                step = max(film.block, (self.batch_size // film.block) * film.block)
                for a in range(0, total, step):
                    b = min(total, a + step)
                    out = self.trace_samples(np.arange(a, b), spp, seed)
                    with Timer(stats, "film"):
                        film.add(a, *out)
                    stats.samples += b - a
                    if progress is not None:
                        progress(b - a)
        except KeyboardInterrupt:
            stats.interrupted = True
        return film

    def _render_parts(self, film, total, spp, seed, progress):
        """The plain tracer's render: parts of whole film blocks (at most PART and ``batch_size``
        samples) go to the workers as a stream, with no batch ends where one worker waits for the
        other; the main thread adds finished parts to the film in sample order (so the sums do
        not depend on which part finished first) while the workers trace the next ones."""
        step = max(film.block, (min(PART, self.batch_size) // film.block) * film.block)
        starts = range(0, total, step)  # lazy: a list of every part would not fit for a huge --spp

        def parts(r):
            return ((a, min(total, a + step)) for a in r)

        stats = self.stats
        if self.workers <= 1:
            results = (self._camera_part(np.arange(a, b), spp, seed) for a, b in parts(starts))
            pending = []
        else:
            pool = self._worker_pool()
            # A bounded window of parts in flight: memory stays at a few parts per worker.
            window = 4 * self.workers
            pending = [pool.submit(self._camera_part, np.arange(a, b), spp, seed) for a, b in parts(starts[:window])]
            results = self._in_order(pool, pending, parts(starts[window:]), spp, seed)
        try:
            for (a, b), (out, nan, part_stats) in zip(parts(starts), results, strict=False):
                self._merge_stats([part_stats], max(self.workers, 1))
                stats.nan_caught += nan
                with Timer(stats, "film"):
                    film.add(a, *out)
                stats.samples += b - a
                if progress is not None:
                    progress(b - a)
        finally:
            # Interrupted: drop the parts not started, let the running ones end.
            for f in pending:
                f.cancel()
            for f in pending:
                if not f.cancelled():
                    f.exception()

    def _in_order(self, pool, pending, rest, spp, seed):
        """Results of the submitted parts in order, topping the window up from ``rest``."""
        rest = iter(rest)
        while pending:
            out = pending[0].result()
            pending.pop(0)
            nxt = next(rest, None)
            if nxt is not None:
                pending.append(pool.submit(self._camera_part, np.arange(*nxt), spp, seed))
            yield out

    def _camera_part(self, flat, spp, seed):
        """Camera paths of the flat sample indices ``flat`` (m,), in the calling thread, into arrays of their own.

        Returns ((rgb, albedo, normal, depth, shape_id), NaN/Inf rows caught, (timings, rays, vertices))."""
        m = len(flat)
        L = np.zeros((m, 3))
        aovs = (np.zeros((m, 3)), np.zeros((m, 3)), np.zeros(m), np.full(m, -1, np.int64))
        pst = RenderStats()
        o, d, o32, d32, t32, key = self.camera_rays(flat, spp, seed, pst)
        st = self._trace_part(d, o32, d32, key, np.arange(m), np.ones((m, 3)), np.ones(m), np.ones(m),
                              np.ones(m, bool), None, t32, L, aovs, 0, None, pst, owned=True)
        return (L, *aovs), K.zero_non_finite(L), st

    def _worker_pool(self):
        if self._pool is None:
            # Each worker is one thread of work: its kernels must not start threads of their own.
            self._pool = ThreadPoolExecutor(self.workers, initializer=serial_kernels)
        return self._pool

    def camera_rays(self, flat: np.ndarray, spp: int, seed: int, stats: RenderStats | None = None):
        """Camera rays and path keys of flat sample indices: (o, d, o32, d32, tmax32, key); timed
        into ``stats`` (default: the render's)."""
        sc = self.scene
        cam = sc.camera
        with Timer(self.stats if stats is None else stats, "camera"):
            return K.camera_rays(flat, spp, rng.seed_mix(seed), sc.width, sc.height, cam.tan_x, cam.tan_y, cam.R,
                                 cam.origin, cam.near_clip, cam.far_clip, cam.aperture_radius, cam.focus_distance)

    def trace_samples(self, flat: np.ndarray, spp: int, seed: int):
        """Trace camera paths for flat sample indices; returns per-sample
        ``(rgb (n, 3), albedo (n, 3), normal (n, 3), depth (n,), shape_id (n,))``."""
        n = len(flat)
        outs = []

        def part(ab):
            # Camera rays made by the worker that traces them: no full-batch ray arrays.
            out, nan, st = self._camera_part(flat[ab[0]:ab[1]], spp, seed)
            outs.append((ab[0], out, nan))
            return st

        self._run_parts(n, part)
        outs.sort(key=lambda x: x[0])
        self.stats.nan_caught += sum(x[2] for x in outs)
        return tuple(np.concatenate([x[1][k] for x in outs]) for k in range(5))

    # -- the loop -------------------------------------------------------------------------
    def _trace(self, o, d, o32, d32, tmax32, key, idx, L, aovs, beta=None, eta=None, prev_pdf=None,
               prev_delta=None, depth=0, nodes=None):
        """Trace n paths, one vertex per iteration, until every path has ended.

        o, d : (n, 3) float64 rays (o32, d32 their float32 copies for Embree; only those and d are
        read) ; tmax32 : (n,) float32 or None ; key : (n,) uint64 ; idx : (n,) distinct rows of
        ``L`` (n_samples, 3) and ``aovs`` the paths write to. Paths start at ``depth`` with throughput
        ``beta`` (default: camera paths). ``nodes = (counts, root)`` counts each path's vertices into
        ``counts[root]``.

        The paths are cut into parts of at most ``PART`` rows; each part is traced to its end by one
        of ``workers`` threads (serial kernels, serial tracer calls), so the live state of a part
        stays in cache and is compacted in place. Paths are independent and write distinct rows,
        so the result does not depend on the cut or on the number of workers."""
        n = len(o)
        beta = np.ones((n, 3)) if beta is None else beta
        eta = np.ones(n) if eta is None else eta
        prev_pdf = np.ones(n) if prev_pdf is None else prev_pdf
        # Camera rays: emission seen directly has MIS weight 1.
        prev_delta = np.ones(n, bool) if prev_delta is None else prev_delta
        counts, root = nodes if nodes is not None else (None, None)
        arrays = (d, o32, d32, key, idx, beta, eta, prev_pdf, prev_delta, root, tmax32)

        def part(ab):
            a, b = ab
            return self._trace_part(*(None if x is None else x[a:b] for x in arrays), L, aovs, depth, counts)

        self._run_parts(n, part)

    def _run_parts(self, n, part):
        """Run ``part((a, b))`` over [0, n) in parts of at most PART rows on the worker threads and
        add the parts' (timings, rays, vertices) to the render's stats."""
        parts = [(a, min(a + PART, n)) for a in range(0, n, PART)]
        workers = min(self.workers, len(parts))
        if workers > 1:
            results = list(self._worker_pool().map(part, parts))
        else:
            results = [part(ab) for ab in parts]
        self._merge_stats(results, workers)

    def _merge_stats(self, results, workers):
        """Add parts' (timings, rays, vertices) to the render's stats; stage seconds are divided by
        the number of workers that ran them at once."""
        st = self.stats
        for timings, rays, vertices in results:
            for k, v in timings.items():
                st.timings[k] += v / max(workers, 1)
            for k, v in rays.items():
                st.rays[k] += v
            st.vertices += vertices

    def _trace_part(self, d, o32, d32, key, idx, beta, eta, prev_pdf, prev_delta, root, tmax32, L, aovs, depth,
                    counts, st=None, owned=False, ref=None):
        """:meth:`_trace` of one part (rows of views into the caller's arrays, which are not modified,
        unless ``owned`` says they belong to this part). ``st`` collects the part's stats.

        Returns (timings (seconds per stage), ray counts, vertices) of the part."""
        sc = self.scene
        integ = sc.integrator
        tracer = self.tracer
        max_depth = integ.depth_bound
        st = RenderStats() if st is None else st
        m = len(d)
        # The part's own state, compacted in place by K.shade.
        if not owned:
            d, o32, d32, key, idx, beta, eta, prev_pdf, prev_delta = (
                np.array(x) for x in (d, o32, d32, key, idx, beta, eta, prev_pdf, prev_delta))
        root = np.zeros(m, np.int64) if root is None else (root if owned else np.array(root))
        ref = np.full(m, -1, np.int64) if ref is None else (ref if owned else np.array(ref))
        paths = PathArrays(d, o32, d32, beta, eta, prev_pdf, prev_delta, key, idx, root, ref)
        shadow = shadow_rays(m)
        env = sc.env.radiance if sc.env is not None else np.zeros(3)
        cam = sc.camera
        aov = Aovs(*aovs)
        while m and depth < max_depth:
            with Timer(st, "intersect"):
                hits = tracer.intersect_raw(o32[:m], d32[:m], tmax32)
                st.rays["camera" if depth == 0 else "bounce"] += m
            if counts is not None:
                with self._lock:
                    K.count_into(counts, root[:m][hits.geom >= 0])

            # One fused stage per vertex: interaction, emission (MIS-weighted), light sampling and
            # BSDF sampling with Russian roulette (kernels.path_kernels.shade).
            with Timer(st, "shade"):
                m_next, n_shadow, n_hit = K.shade(
                    RawHits(hits.geom, hits.prim, hits.u, hits.v, hits.t), tracer.tri_offset, paths, L, depth,
                    not (integ.hide_emitters and depth == 0), depth + 1 < max_depth, depth + 1 >= integ.rr_depth,
                    sc.geo, sc.lights, sc.mats, env, sc.env is not None, sc.extent, depth == 0, aov, cam.origin,
                    cam.forward, shadow)
            st.vertices += n_hit
            if depth + 1 >= max_depth:
                break

            # Shadow rays of the light samples.
            if sc.emitters and n_shadow:
                with Timer(st, "shadow"):
                    occ = tracer.occluded(shadow.so32[:n_shadow], shadow.sd32[:n_shadow], shadow.st32[:n_shadow],
                                          scratch_tmax=True, serial=True)
                    st.rays["shadow"] += n_shadow
                    K.add_unoccluded(L, shadow.s_idx, occ, shadow.contrib)
            m = m_next
            tmax32 = None
            depth += 1
        return st.timings, st.rays, st.vertices
