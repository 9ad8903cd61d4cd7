"""Wavefront unidirectional path tracer (Mitsuba's ``path``): NEE + BSDF sampling with MIS.

One iteration of the loop advances every live path by one vertex, in named stages over
compacted arrays: ``camera`` -> (``intersect`` -> ``shade`` (interaction, emission, light sampling, BSDF sampling
and Russian roulette, fused in one compiled kernel that also compacts the surviving paths) -> ``shadow``) per
depth. The wavefront is cut into parts that worker threads trace to their end independently. ``max_depth`` counts path
segments (1 = emitters seen directly); Russian roulette starts when the path has ``rr_depth``
segments, survival ``min(max(beta) * eta^2, 0.95)``. Random numbers come from
:mod:`nlnrc_style.rng` keyed by (seed, pixel, sample, dimension).
"""

from __future__ import annotations

import threading
import time
from collections import defaultdict
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field

import numba
import numpy as np

from .. import rng
from ..film import Film
from ..kernels import path_kernels as K

# Samples per wavefront of the integrators that keep per-vertex state (path tree, cache); the plain
# tracer uses PLAIN_BATCH (fewer batch ends, where a worker waits for the other's last part).
DEFAULT_BATCH = 1 << 18
PLAIN_BATCH = 1 << 20
# Rows of the wavefront that one worker thread traces to the end. On the benchmark's Cornell box
# 32k-row parts in 1M-sample batches took 2.32 s against 2.49 s for 16k rows in 256k batches
# (one sweep of part and batch sizes, best of 3 each).
PART = 1 << 15


@dataclass
class RenderStats:
    """Counters and timings of one render (seconds per named stage; stages that run on several
    worker threads at once count their worker-seconds divided by the number of workers)."""

    timings: dict = field(default_factory=lambda: defaultdict(float))
    rays: dict = field(default_factory=lambda: defaultdict(int))
    nan_caught: int = 0
    samples: int = 0
    vertices: int = 0
    interrupted: bool = False

    def as_dict(self) -> dict:
        return {"timings_s": dict(self.timings), "rays": dict(self.rays), "rays_total": sum(self.rays.values()),
                "nan_caught": self.nan_caught, "samples": self.samples, "vertices": self.vertices,
                "interrupted": self.interrupted}


class _Timer:
    def __init__(self, stats: RenderStats, name: str):
        self.stats, self.name = stats, name

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.stats.timings[self.name] += time.perf_counter() - self.t0


class PathTracer:
    #: Extra per-sample AOVs that :meth:`trace_samples` returns (a dict) after the standard five.
    film_extras: tuple[str, ...] = ()

    """Render a scene with the wavefront path tracer.

    Parameters
    ----------
    scene : Scene
    tracer : EmbreeTracer or NumpyTracer
    batch_size : int, samples per wavefront (rounded down to whole film blocks)

    Paths are traced by ``tracer.threads`` worker threads (1 when the tracer has no ``threads``).
    """

    def __init__(self, scene, tracer, batch_size: int | None = None):
        self.scene = scene
        self.tracer = tracer
        self.batch_size = batch_size or self.default_batch()
        self.workers = getattr(tracer, "threads", 1)
        self._pool = None
        self._lock = threading.Lock()

    def default_batch(self) -> int:
        """Samples per wavefront when none is given (the plain tracer keeps no per-vertex state)."""
        return PLAIN_BATCH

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
        """Render ``spp`` samples per pixel. ``progress(n)`` is called after each batch with the
        number of samples done. Ctrl-C stops after the current stage and keeps the film so far
        (``stats.interrupted``)."""
        sc = self.scene
        film = Film(sc.width, sc.height, spp, self.film_extras)
        stats = stats if stats is not None else RenderStats()
        self.stats = stats
        total = sc.width * sc.height * spp
        step = max(film.block, (self.batch_size // film.block) * film.block)
        try:
            for a in range(0, total, step):
                b = min(total, a + step)
                out = self.trace_samples(np.arange(a, b), spp, seed)
                with _Timer(stats, "film"):
                    film.add(a, *out)
                stats.samples += b - a
                if progress is not None:
                    progress(b - a)
        except KeyboardInterrupt:
            stats.interrupted = True
        return film

    def camera_rays(self, flat: np.ndarray, spp: int, seed: int):
        """Camera rays and path keys of flat sample indices: (o, d, o32, d32, tmax32, key)."""
        sc = self.scene
        cam = sc.camera
        with _Timer(self.stats, "camera"):
            return K.camera_rays(flat, spp, rng.seed_mix(seed), sc.width, sc.height, cam.tan_x, cam.tan_y, cam.R,
                                 cam.origin, cam.near_clip, cam.far_clip, cam.aperture_radius, cam.focus_distance)

    def trace_samples(self, flat: np.ndarray, spp: int, seed: int):
        """Trace camera paths for flat sample indices; returns per-sample
        ``(rgb (n, 3), albedo (n, 3), normal (n, 3), depth (n,), shape_id (n,))``."""
        n = len(flat)
        # Filled part by part by the workers (zeroed, traced, checked while the rows are in cache).
        L = np.empty((n, 3))
        aovs = (np.empty((n, 3)), np.empty((n, 3)), np.empty(n), np.empty(n, dtype=np.int64))
        sc, cam = self.scene, self.scene.camera
        seed_mix = rng.seed_mix(seed)
        nan = []

        def part(ab):
            # Camera rays made by the worker that traces them: no full-batch ray arrays.
            a, b = ab
            m = b - a
            L[a:b] = 0.0
            aovs[0][a:b], aovs[1][a:b], aovs[2][a:b], aovs[3][a:b] = 0.0, 0.0, 0.0, -1
            pst = RenderStats()
            with _Timer(pst, "camera"):
                o, d, o32, d32, t32, key = K.camera_rays(
                    flat[a:b], spp, seed_mix, sc.width, sc.height, cam.tan_x, cam.tan_y, cam.R, cam.origin,
                    cam.near_clip, cam.far_clip, cam.aperture_radius, cam.focus_distance)
            out = self._trace_part(d, o32, d32, key, np.arange(a, b), np.ones((m, 3)), np.ones(m), np.ones(m),
                                   np.ones(m, bool), None, t32, L, aovs, 0, None, pst, owned=True)
            nan.append(K.zero_non_finite(L[a:b]))
            return out

        self._run_parts(n, part)
        self.stats.nan_caught += sum(nan)
        return (L, *aovs)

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
            if self._pool is None:
                # Each worker is one thread of work: its kernels must not start numba threads.
                self._pool = ThreadPoolExecutor(self.workers, initializer=numba.set_num_threads, initargs=(1,))
            results = list(self._pool.map(part, parts))
        else:
            results = [part(ab) for ab in parts]
        st = self.stats
        for timings, rays, vertices in results:
            for k, v in timings.items():
                st.timings[k] += v / max(workers, 1)
            for k, v in rays.items():
                st.rays[k] += v
            st.vertices += vertices

    def _trace_part(self, d, o32, d32, key, idx, beta, eta, prev_pdf, prev_delta, root, tmax32, L, aovs, depth,
                    counts, st=None, owned=False):
        """:meth:`_trace` of one part (rows of views into the caller's arrays, which are not modified,
        unless ``owned`` says they belong to this part). ``st`` collects the part's stats.

        Returns (timings (seconds per stage), ray counts, vertices) of the part."""
        sc = self.scene
        integ = sc.integrator
        tracer = self.tracer
        max_depth = integ.max_depth if integ.max_depth >= 0 else 1 << 30
        st = RenderStats() if st is None else st
        m = len(d)
        # The part's own state, compacted in place by K.shade.
        if not owned:
            d, o32, d32, key, idx, beta, eta, prev_pdf, prev_delta = (
                np.array(x) for x in (d, o32, d32, key, idx, beta, eta, prev_pdf, prev_delta))
        root = np.zeros(m, np.int64) if root is None else np.array(root)
        so32, sd32 = np.empty((m, 3), np.float32), np.empty((m, 3), np.float32)
        st32, s_idx, contrib = np.empty(m, np.float32), np.empty(m, np.int64), np.empty((m, 3))
        n_em = len(sc.emitters)
        env = sc.env.radiance if sc.env is not None else np.zeros(3)
        cam = sc.camera
        while m and depth < max_depth:
            with _Timer(st, "intersect"):
                hits = tracer.intersect_raw(o32[:m], d32[:m], tmax32)
                st.rays["camera" if depth == 0 else "bounce"] += m
            if counts is not None:
                with self._lock:
                    K.count_into(counts, root[:m][hits.geom >= 0])

            # One fused stage per vertex: interaction, emission (MIS-weighted), light sampling and
            # BSDF sampling with Russian roulette (kernels.path_kernels.shade).
            with _Timer(st, "shade"):
                m_next, n_shadow, n_hit = K.shade(
                    hits.geom, hits.prim, tracer.tri_offset, hits.u, hits.v, hits.t, d, beta, eta, prev_pdf,
                    prev_delta, key, idx, root, L, depth,
                    not (integ.hide_emitters and depth == 0), depth + 1 < max_depth, depth + 1 >= integ.rr_depth,
                    sc.geo, sc.lights, sc.mat_code, sc.mat_prm, sc.mat_smooth, env, sc.env is not None, sc.extent,
                    depth == 0, *aovs, sc.mat_albedo, cam.origin, cam.forward, o32, d32, so32, sd32, st32, s_idx,
                    contrib)
            st.vertices += n_hit
            if depth + 1 >= max_depth:
                break

            # Shadow rays of the light samples.
            if n_em and n_shadow:
                with _Timer(st, "shadow"):
                    occ = tracer.occluded(so32[:n_shadow], sd32[:n_shadow], st32[:n_shadow], scratch_tmax=True,
                                          serial=True)
                    st.rays["shadow"] += n_shadow
                    K.add_unoccluded(L, s_idx, occ, contrib)
            m = m_next
            tmax32 = None
            depth += 1
        return st.timings, st.rays, st.vertices
