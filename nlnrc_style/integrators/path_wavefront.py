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

import numpy as np

from ..kernels import path_kernels as K
from ..kernels.bundles import PathArrays, aovs
from .base import PART, Integrator, add_part, drop_pending
from .batch import NO_BLOCK, PathBatch, PathState
from .plain_paths import PlainPaths
from .stats import RenderStats


class PathTracer(Integrator):
    """Render a scene with the wavefront path tracer (every path on the fused route,
    :class:`~.plain_paths.PlainPaths`); parts of at most ``min(PART, batch_size)`` samples."""

    def __init__(self, scene, tracer, batch_size: int | None = None):
        super().__init__(scene, tracer, batch_size)
        self.plain = PlainPaths(self)
        self.blocks = None

    def default_batch(self) -> int:
        return PART

    def _fill(self, film, total, spp, seed, progress):
        """The plain tracer's render: parts of whole film blocks (at most PART and ``batch_size``
        samples) go to the workers as a stream, with no batch ends where one worker waits for the
        other; the main thread adds finished parts to the film in sample order (so the sums do
        not depend on which part finished first) while the workers trace the next ones."""
        step = max(film.block, (min(PART, self.batch_size) // film.block) * film.block)
        starts = range(0, total, step)  # lazy: a list of every part would not fit for a huge --spp

        def parts(r):
            return ((a, min(total, a + step)) for a in r)

        stats = self.stats
        if self.workers.n <= 1:
            results = (self._camera_part(np.arange(a, b), spp, seed) for a, b in parts(starts))
            pending = []
        else:
            pool = self.workers.pool()
            # A bounded window of parts in flight: memory stays at a few parts per worker.
            window = 4 * self.workers.n
            pending = [pool.submit(self._camera_part, np.arange(a, b), spp, seed) for a, b in parts(starts[:window])]
            results = self._in_order(pool, pending, parts(starts[window:]), spp, seed)
        try:
            for (a, b), (out, nan, part_stats) in zip(parts(starts), results, strict=False):
                add_part(film, stats, a, b, out, part_stats, nan, max(self.workers.n, 1), progress)
        finally:
            drop_pending(pending)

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
        aov = aovs(m)
        pst = RenderStats()
        rays = self.camera_rays(flat, spp, seed, pst)
        o, d, o32, d32, t32, key = rays
        ref = np.full(m, NO_BLOCK, np.int64)
        if self.blocks is not None:
            # Per-path blocks start at the camera; the fused route carries their references.
            with self.plain.lock:
                b = PathBatch.start(rays, PathState(), root=flat)
                self.blocks.start(b, fresh=False)
                ref = b.ref
        # Tree root = the film sample.
        paths = PathArrays(d, o32, d32, np.ones((m, 3)), np.ones(m), np.ones(m), np.ones(m, bool), key, np.arange(m),
                           np.array(flat, np.int64), ref)  # a copy: compacted in place
        st = self.plain.trace_part(paths, m, t32, L, aov, 0, None, pst)
        return (L, *aov), K.zero_non_finite(L), st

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

        self.workers.run(n, part, self.stats)
        outs.sort(key=lambda x: x[0])
        self.stats.nan_caught += sum(x[2] for x in outs)
        return tuple(np.concatenate([x[1][k] for x in outs]) for k in range(5))
