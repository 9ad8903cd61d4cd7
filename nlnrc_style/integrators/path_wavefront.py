"""Wavefront unidirectional path tracer (Mitsuba's ``path``): NEE + BSDF sampling with MIS.

One iteration of the loop advances every live path by one vertex, in named stages over
compacted arrays: ``camera`` -> (``intersect`` -> ``shade`` (interaction, emission, light sampling, BSDF sampling
and Russian roulette, fused in one compiled kernel) -> ``shadow`` -> ``compact``) per depth. ``max_depth`` counts path
segments (1 = emitters seen directly); Russian roulette starts when the path has ``rr_depth``
segments, survival ``min(max(beta) * eta^2, 0.95)``. Random numbers come from
:mod:`nlnrc_style.rng` keyed by (seed, pixel, sample, dimension).
"""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field

import numpy as np

from .. import rng
from ..film import Film
from ..kernels import path_kernels as K

DEFAULT_BATCH = 1 << 18


@dataclass
class RenderStats:
    """Counters and timings of one render (seconds per named stage)."""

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
    """

    def __init__(self, scene, tracer, batch_size: int | None = None):
        self.scene = scene
        self.tracer = tracer
        self.batch_size = batch_size or DEFAULT_BATCH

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
        st = self.stats
        n = len(flat)
        o, d, o32, d32, t32, key = self.camera_rays(flat, spp, seed)
        L = np.zeros((n, 3))
        aovs = (np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.full(n, -1, dtype=np.int64))
        self._trace(o, d, o32, d32, t32, key, np.arange(n), L, aovs)
        bad = ~np.all(np.isfinite(L), axis=1)
        if np.any(bad):
            st.nan_caught += int(bad.sum())
            L[bad] = 0.0
        return (L, *aovs)

    # -- the loop -------------------------------------------------------------------------
    def _trace(self, o, d, o32, d32, tmax32, key, idx, L, aovs, beta=None, eta=None, prev_pdf=None,
               prev_delta=None, depth=0, nodes=None):
        """Advance the wavefront one vertex per iteration until every path has ended.

        o, d : (n, 3) float64 rays (o32, d32 their float32 copies for Embree) ; key : (n,) uint64 ;
        idx : (n,) rows of ``L`` (n_samples, 3) and ``aovs`` the paths write to. Paths start at
        ``depth`` with throughput ``beta`` (default: camera paths). ``nodes = (counts, root)``
        counts each path's vertices into ``counts[root]``."""
        sc = self.scene
        st = self.stats
        integ = sc.integrator
        max_depth = integ.max_depth if integ.max_depth >= 0 else 1 << 30
        n = len(o)
        beta = np.ones((n, 3)) if beta is None else beta
        eta = np.ones(n) if eta is None else eta
        prev_pdf = np.ones(n) if prev_pdf is None else prev_pdf
        # Camera rays: emission seen directly has MIS weight 1.
        prev_delta = np.ones(n, bool) if prev_delta is None else prev_delta
        n_em = len(sc.emitters)
        env = sc.env.radiance if sc.env is not None else np.zeros(3)
        cam = sc.camera
        counts, root = nodes if nodes is not None else (None, None)
        while len(idx) and depth < max_depth:
            with _Timer(st, "intersect"):
                hits = self.tracer.intersect(o32, d32, tmax32)
                st.rays["camera" if depth == 0 else "bounce"] += len(idx)

            # One fused stage per vertex: interaction, emission (MIS-weighted), light sampling and
            # BSDF sampling with Russian roulette (kernels.path_kernels.shade).
            with _Timer(st, "shade"):
                (so32, sd32, st32, contrib, valid, o, d, beta, eta, prev_pdf, prev_delta, alive) = K.shade(
                    hits.tri, hits.u, hits.v, hits.t, d, beta, eta, prev_pdf, prev_delta, key, idx, L, depth,
                    not (integ.hide_emitters and depth == 0), depth + 1 < max_depth, depth + 1 >= integ.rr_depth,
                    sc.geo, sc.lights, sc.mat_code, sc.mat_prm, sc.mat_smooth, env, sc.env is not None, sc.extent,
                    depth == 0, *aovs, sc.mat_albedo, cam.origin, cam.forward)
                hit = hits.tri >= 0
            st.vertices += int(np.count_nonzero(hit))
            if counts is not None:
                K.count_into(counts, root[hit])
            if depth + 1 >= max_depth:
                break

            # Shadow rays of the light samples.
            if n_em:
                with _Timer(st, "shadow"):
                    live = K.compact_index(valid)
                    if len(live):
                        occ = self.tracer.occluded(*K.gather_rays(live, so32, sd32, st32), scratch_tmax=True)
                        st.rays["shadow"] += len(live)
                        K.add_unoccluded(L, idx, live, occ, contrib)

            # Compact the live paths.
            with _Timer(st, "compact"):
                keep = K.compact_index(alive)
                o, d, o32, d32, beta, eta, prev_pdf, prev_delta, idx, key = K.compact_paths(
                    keep, o, d, beta, eta, prev_pdf, prev_delta, idx, key)
                if root is not None:
                    root = root[keep]
                tmax32 = None
            depth += 1
