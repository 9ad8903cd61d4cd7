"""Wavefront unidirectional path tracer (Mitsuba's ``path``): NEE + BSDF sampling with MIS.

One iteration of the loop advances every live path by one vertex, in named stages over
compacted arrays: ``camera`` -> (``intersect`` -> ``emission`` -> ``light_sampling`` (shadow
rays) -> ``bsdf_sampling`` -> ``roulette`` -> ``compact``) per depth. ``max_depth`` counts path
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
from ..interaction import power_heuristic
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
    """Render a scene with the wavefront path tracer.

    Parameters
    ----------
    scene : Scene
    tracer : EmbreeTracer or NumpyTracer
    batch_size : int, samples per wavefront (rounded down to whole film blocks)
    """

    def __init__(self, scene, tracer, batch_size: int = DEFAULT_BATCH):
        self.scene = scene
        self.tracer = tracer
        self.batch_size = batch_size

    # -- public ---------------------------------------------------------------------------
    def render(self, spp: int, seed: int = 0, progress=None, stats: RenderStats | None = None) -> Film:
        """Render ``spp`` samples per pixel. ``progress(n)`` is called after each batch with the
        number of samples done. Ctrl-C stops after the current stage and keeps the film so far
        (``stats.interrupted``)."""
        sc = self.scene
        film = Film(sc.width, sc.height, spp)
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

    def trace_samples(self, flat: np.ndarray, spp: int, seed: int):
        """Trace camera paths for flat sample indices; returns per-sample
        ``(rgb (n, 3), albedo (n, 3), normal (n, 3), depth (n,), shape_id (n,))``."""
        sc = self.scene
        st = self.stats
        cam = sc.camera
        n = len(flat)
        pixel = flat // spp
        key = rng.path_keys(seed, pixel, flat % spp)
        with _Timer(st, "camera"):
            px = (pixel % sc.width).astype(np.float64)
            py = (pixel // sc.width).astype(np.float64)
            fx = (px + rng.uniform(key, rng.DIM_FILM_X)) / sc.width
            fy = (py + rng.uniform(key, rng.DIM_FILM_Y)) / sc.height
            lens = rng.uniform2(key, rng.DIM_LENS_X) if cam.aperture_radius > 0 else None
            o, d, tmax = cam.generate_rays(fx, fy, lens)
        L = np.zeros((n, 3))
        aov_albedo = np.zeros((n, 3))
        aov_normal = np.zeros((n, 3))
        aov_depth = np.zeros(n)
        aov_shape = np.full(n, -1, dtype=np.int64)
        self._trace(o, d, tmax, key, np.arange(n), L, (aov_albedo, aov_normal, aov_depth, aov_shape))
        bad = ~np.all(np.isfinite(L), axis=1)
        if np.any(bad):
            st.nan_caught += int(bad.sum())
            L[bad] = 0.0
        return L, aov_albedo, aov_normal, aov_depth, aov_shape

    # -- the loop -------------------------------------------------------------------------
    def _trace(self, o, d, tmax, key, idx, L, aovs):
        sc = self.scene
        st = self.stats
        integ = sc.integrator
        max_depth = integ.max_depth if integ.max_depth >= 0 else 1 << 30
        n = len(o)
        beta = np.ones((n, 3))
        eta = np.ones(n)
        prev_pdf = np.ones(n)
        prev_delta = np.ones(n, bool)  # camera rays: emission seen directly has MIS weight 1
        n_em = len(sc.emitters)
        depth = 0
        if max_depth == 0:
            return
        while len(idx):
            with _Timer(st, "intersect"):
                hits = self.tracer.intersect(o, d, tmax)
                st.rays["camera" if depth == 0 else "bounce"] += len(idx)
            visible = not (integ.hide_emitters and depth == 0)
            miss = hits.tri < 0

            # Emission from the environment for escaped rays.
            with _Timer(st, "emission"):
                if sc.env is not None and visible and np.any(miss):
                    mi = np.nonzero(miss)[0]
                    w = np.where(prev_delta[mi], 1.0,
                                 power_heuristic(prev_pdf[mi], np.full(len(mi), 0.25 / np.pi / n_em)))
                    L[idx[mi]] += beta[mi] * sc.env.radiance * w[:, None]

            # Compact: drop escaped paths.
            with _Timer(st, "compact"):
                hit = np.nonzero(~miss)[0]
                if len(hit) < len(miss):
                    idx, key, d, beta, eta = idx[hit], key[hit], d[hit], beta[hit], eta[hit]
                    prev_pdf, prev_delta = prev_pdf[hit], prev_delta[hit]
                    hits = type(hits)(hits.tri[hit], hits.u[hit], hits.v[hit], hits.t[hit])
            if not len(idx):
                break
            st.vertices += len(idx)

            # Surface interaction and emission of area lights hit by BSDF sampling (MIS-weighted).
            with _Timer(st, "interaction"):
                p, ng, frame, wo_l, mat, le = K.interact_emit(
                    hits.tri, hits.u, hits.v, hits.t, d, beta, prev_pdf, prev_delta, visible,
                    sc.tri_p, sc.tri_n, sc.tri_ng, sc.tri_shape, sc.tri_sphere, sc.shape_center,
                    sc.shape_radius, sc.shape_flip, sc.shape_material, sc.materials.twosided,
                    sc.tri_emitter, sc.emitter_radiance, sc.em_area, max(n_em, 1))
                L[idx] += le
            if depth == 0:
                self._write_aovs(p, frame, mat, hits.tri, idx, aovs)

            # Continue tracing the path at this point?
            if depth + 1 >= max_depth:
                break

            # Light sampling (next-event estimation) with shadow rays.
            if n_em:
                with _Timer(st, "light_sampling"):
                    contrib, so, sd, stmax, valid = K.light_sample(
                        key, depth, p, ng, frame, wo_l, mat, beta, sc.mat_code, sc.mat_prm, sc.mat_smooth,
                        sc.em_type, sc.emitter_radiance, sc.em_pos, sc.em_area, sc.em_tri_start,
                        sc.em_tri_count, sc.em_tris, sc.em_cdf, sc.tri_p, sc.tri_ng, sc.extent)
                    live = np.nonzero(valid)[0]
                with _Timer(st, "shadow"):
                    if len(live):
                        occ = self.tracer.occluded(so[live], sd[live], stmax[live])
                        st.rays["shadow"] += len(live)
                        vis = live[~occ]
                        L[idx[vis]] += contrib[vis]

            # BSDF sampling for the next direction, then Russian roulette.
            with _Timer(st, "bsdf_sampling"):
                o, d, beta, eta, prev_pdf, prev_delta, alive = K.scatter(
                    key, depth, p, ng, frame, wo_l, mat, beta, eta, sc.mat_code, sc.mat_prm,
                    depth + 1 >= integ.rr_depth, sc.extent)

            # Compact the live paths.
            with _Timer(st, "compact"):
                keep = np.nonzero(alive)[0]
                if len(keep) < len(alive):
                    o, d, beta, eta, prev_pdf, prev_delta = (o[keep], d[keep], beta[keep], eta[keep],
                                                             prev_pdf[keep], prev_delta[keep])
                    idx, key = idx[keep], key[keep]
                tmax = None
            depth += 1

    def _write_aovs(self, p, frame, mat, tri, idx, aovs):
        albedo, normal, zdepth, shape = aovs
        sc = self.scene
        albedo[idx] = sc.mat_albedo[mat]
        normal[idx] = frame[:, 2]
        zdepth[idx] = sc.camera.depth(p)
        shape[idx] = sc.tri_shape[tri]
