"""What every integrator shares: the render loop over film blocks, camera rays, worker threads.

An integrator is an :class:`Integrator` that implements :meth:`Integrator.trace_samples`; the
vertex stages, styles and fused routes it uses are objects it holds (``engine.VertexStep``,
``styling.StyleEval``, ``plain_paths.PlainPaths``), not classes it inherits from.
"""

from __future__ import annotations

import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from .. import rng
from ..film import Film
from ..kernels import path_kernels as K
from ..kernels import serial_kernels
from .stats import RenderStats, Timer

# Samples per wavefront of the integrators that keep per-vertex state (path tree, cache); the plain
# tracer streams parts instead (see PathTracer).
DEFAULT_BATCH = 1 << 18
# Rows of the wavefront that one worker thread traces to the end. On the benchmark's Cornell box,
# with parts streamed to the workers, 8k / 16k / 32k / 64k-row parts took 2.24 / 2.14 / 2.10 /
# 2.14 s (alternating, best of 4 each): smaller parts pay more per-call overhead, larger ones
# leave the cache.
PART = 1 << 15


class Workers:
    """Worker threads that trace parts of a wavefront (each runs its kernels serially)."""

    def __init__(self, n: int):
        self.n = n
        self._pool = None

    def pool(self) -> ThreadPoolExecutor:
        if self._pool is None:
            # Each worker is one thread of work: its kernels must not start threads of their own.
            self._pool = ThreadPoolExecutor(self.n, initializer=serial_kernels)
        return self._pool

    def run(self, n: int, part, stats: RenderStats) -> None:
        """Run ``part((a, b))`` over [0, n) in parts of at most PART rows on the workers and add
        the parts' (timings, rays, vertices) to ``stats``."""
        self.submit(n, part, inline=True)(stats)

    def submit(self, n: int, part, inline: bool = False):
        """:meth:`run` without waiting: returns ``wait(stats)``, which waits for the parts and
        adds their stats. The parts run on the workers meanwhile (with one worker, or with
        ``inline`` and a single part, in the calling thread at ``wait``)."""
        parts = even_parts(n, self.n)
        workers = min(self.n, len(parts)) if inline else self.n
        if workers > 1:
            futures = [self.pool().submit(part, ab) for ab in parts]

            def wait(stats):
                merge_stats(stats, [f.result() for f in futures], workers)
        else:
            def wait(stats):
                merge_stats(stats, [part(ab) for ab in parts], workers)
        return wait


def even_parts(n: int, workers: int) -> list[tuple[int, int]]:
    """[0, n) cut into parts of at most PART rows, as many as the fewest whole rounds of
    ``workers`` need and of equal size (within a row), so that no worker is left with a short
    tail while another traces a full part."""
    if n <= 0:
        return []
    k = -(-n // PART)
    if workers > 1 and k > 1:
        k = -(-k // workers) * workers
    cuts = [n * i // k for i in range(k + 1)]
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]


def merge_stats(stats: RenderStats, results, workers: int) -> None:
    """Add parts' (timings, rays, vertices) to ``stats``; stage seconds are divided by the number
    of workers that ran them at once."""
    for timings, rays, vertices in results:
        for k, v in timings.items():
            stats.timings[k] += v / max(workers, 1)
        for k, v in rays.items():
            stats.rays[k] += v
        stats.vertices += vertices


def add_part(film: Film, stats: RenderStats, a: int, b: int, out, part_stats, nan: int, workers: int,
             progress) -> None:
    """Add a finished part's samples [a, b) (per-sample outputs ``out``) to ``film`` and its
    (timings, rays, vertices) and ``nan`` rows caught to ``stats``; report them to ``progress``."""
    merge_stats(stats, [part_stats], workers)
    stats.nan_caught += nan
    with Timer(stats, "film"):
        film.add(a, *out)
    stats.samples += b - a
    if progress is not None:
        progress(b - a)


def drop_pending(futures) -> None:
    """After an interruption: cancel the futures not started and let the running ones end."""
    for f in futures:
        f.cancel()
    for f in futures:
        if not f.cancelled():
            f.exception()


class Integrator:
    """Render a scene sample by sample into a :class:`~nlnrc_style.film.Film`.

    Parameters
    ----------
    scene : Scene
    tracer : EmbreeTracer or NumpyTracer
    batch_size : int, samples per wavefront (rounded down to whole film blocks)

    Subclasses implement :meth:`trace_samples`. Paths are traced by ``tracer.threads`` worker
    threads (1 when the tracer has no ``threads``)."""

    #: Extra per-sample AOVs that :meth:`trace_samples` returns (a dict) after the standard five.
    film_extras: tuple[str, ...] = ()

    def __init__(self, scene, tracer, batch_size: int | None = None):
        self.scene = scene
        self.tracer = tracer
        self.batch_size = batch_size or self.default_batch()
        self.workers = Workers(getattr(tracer, "threads", 1))
        self.stats = RenderStats()

    def default_batch(self) -> int:
        """Samples per wavefront when none is given."""
        return DEFAULT_BATCH

    def trace_samples(self, flat: np.ndarray, spp: int, seed: int):
        """Per-sample ``(rgb (n, 3), albedo (n, 3), normal (n, 3), depth (n,), shape_id (n,)[, extras])``
        of the flat sample indices ``flat`` (pixel * spp + sample)."""
        raise NotImplementedError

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
        self.stats = stats if stats is not None else RenderStats()
        try:
            self._fill(film, sc.width * sc.height * spp, spp, seed, progress)
        except KeyboardInterrupt:
            self.stats.interrupted = True
        return film

    def _fill(self, film: Film, total: int, spp: int, seed: int, progress) -> None:
        """Add all ``total`` samples to ``film``, one wavefront of ``batch_size`` at a time."""
        stats = self.stats
        step = max(film.block, (self.batch_size // film.block) * film.block)
        for a in range(0, total, step):
            b = min(total, a + step)
            out = self.trace_samples(np.arange(a, b), spp, seed)
            with Timer(stats, "film"):
                film.add(a, *out)
            stats.samples += b - a
            if progress is not None:
                progress(b - a)

    def camera_rays(self, flat: np.ndarray, spp: int, seed: int, stats: RenderStats | None = None):
        """Camera rays and path keys of flat sample indices: (o, d, o32, d32, tmax32, key); timed
        into ``stats`` (default: the render's)."""
        return camera_rays(self.scene, flat, spp, seed, self.stats if stats is None else stats)

    def finish(self, L: np.ndarray) -> np.ndarray:
        """Zero the rows of L (n, 3) that are not finite and count them in the stats."""
        self.stats.nan_caught += K.zero_non_finite(L)
        return L


def camera_rays(sc, flat: np.ndarray, spp: int, seed: int, stats: RenderStats, offset: np.ndarray | None = None):
    """Camera rays and path keys of flat sample indices (pixel * spp + sample):
    (o, d, o32, d32, tmax32, key), timed into ``stats``.

    ``offset`` (n, 2), in pixels, moves each sample's image position while keeping its own lens
    sample and key (the auxiliary rays of feature lines); None is no offset."""
    cam = sc.camera
    off = np.zeros((len(flat), 2)) if offset is None else np.ascontiguousarray(offset, np.float64)
    if off.shape != (len(flat), 2):
        raise ValueError(f"camera offset: expected shape ({len(flat)}, 2), got {off.shape}")
    with Timer(stats, "camera"):
        return K.camera_rays(flat, spp, rng.seed_mix(seed), sc.width, sc.height, cam.tan_x, cam.tan_y, cam.R,
                             cam.origin, cam.near_clip, cam.far_clip, cam.kernel_aperture, cam.focus_distance, off,
                             cam.rfilter.table)


class OffsetCamera:
    """The camera samples of a wavefront, flat indices ``flat`` (n,) at ``spp`` samples per pixel
    and ``seed``, for the auxiliary frames of feature lines (:meth:`~.batch.BlockSpec.set_camera`):
    ``camera(rows (m,), offset (m * k, 2))`` gives the camera rays of the samples ``flat[rows]``,
    each repeated k times and moved by ``offset`` pixels with its own lens sample."""

    def __init__(self, sc, flat: np.ndarray, spp: int, seed: int, stats: RenderStats):
        self.scene, self.flat, self.spp, self.seed, self.stats = sc, np.asarray(flat, np.int64), spp, seed, stats

    def __call__(self, rows: np.ndarray, offset: np.ndarray):
        flat = self.flat[np.repeat(rows, len(offset) // max(len(rows), 1))]
        return camera_rays(self.scene, flat, self.spp, self.seed, self.stats, offset)


def offset_camera(sc, flat: np.ndarray, spp: int, seed: int, stats: RenderStats) -> OffsetCamera:
    """The :class:`OffsetCamera` of a wavefront's camera samples."""
    return OffsetCamera(sc, flat, spp, seed, stats)
