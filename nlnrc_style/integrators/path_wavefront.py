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
from ..interaction import emitter_pdf_area, power_heuristic, sample_lights, surface_interaction
from ..tracing import spawn_origin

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
            miss = hits.tri < 0

            # Emission from the environment for escaped rays.
            with _Timer(st, "emission"):
                if sc.env is not None and np.any(miss) and not (integ.hide_emitters and depth == 0):
                    mi = np.nonzero(miss)[0]
                    w = np.where(prev_delta[mi], 1.0,
                                 power_heuristic(prev_pdf[mi], np.full(len(mi), 0.25 / np.pi / n_em)))
                    L[idx[mi]] += beta[mi] * sc.env.radiance * w[:, None]

            # Compact: drop escaped paths.
            hit = np.nonzero(~miss)[0]
            if len(hit) < len(miss):
                idx, key, d, beta, eta = idx[hit], key[hit], d[hit], beta[hit], eta[hit]
                prev_pdf, prev_delta = prev_pdf[hit], prev_delta[hit]
                hits = type(hits)(hits.tri[hit], hits.u[hit], hits.v[hit], hits.t[hit])
            if not len(idx):
                break
            st.vertices += len(idx)
            with _Timer(st, "interaction"):
                si = surface_interaction(sc, hits, d)
            if depth == 0:
                self._write_aovs(si, idx, aovs)

            # Emission of area lights hit by BSDF sampling, MIS-weighted against light sampling.
            with _Timer(st, "emission"):
                em = si.emitter
                has_em = em >= 0
                if np.any(has_em) and not (integ.hide_emitters and depth == 0):
                    ei = np.nonzero(has_em)[0]
                    cos_l = np.einsum("ij,ij->i", si.wo[ei], si.ns[ei])
                    le = np.where((cos_l > 0.0)[:, None], sc.emitter_radiance[em[ei]], 0.0)
                    pdf_l = emitter_pdf_area(sc, em[ei], si.t[ei], cos_l)
                    w = np.where(prev_delta[ei], 1.0, power_heuristic(prev_pdf[ei], pdf_l))
                    L[idx[ei]] += beta[ei] * le * w[:, None]

            # Continue tracing the path at this point?
            if depth + 1 >= max_depth:
                break

            nh = len(idx)
            kinds = sc.materials.kinds
            wi_local = np.zeros((nh, 3))
            weight = np.zeros((nh, 3))
            bs_pdf = np.zeros(nh)
            bs_delta = np.zeros(nh, bool)
            bs_eta = np.ones(nh)
            groups = [(k, np.nonzero(si.kind == k)[0]) if len(kinds) > 1 else (k, np.arange(nh))
                      for k in range(len(kinds))]
            groups = [(k, g) for k, g in groups if len(g)]

            # Light sampling (next-event estimation) at vertices with a non-delta lobe.
            if n_em:
                with _Timer(st, "light_sampling"):
                    smooth = [(k, g) for k, g in groups if kinds[k].has_smooth]
                    nee = np.concatenate([g for _, g in smooth]) if smooth else np.zeros(0, np.int64)
                    if len(nee):
                        kd = key[nee]
                        ls = sample_lights(sc, si.p[nee], rng.uniform(kd, rng.bounce_dim(depth, rng.OFF_LIGHT_SELECT)),
                                           rng.uniform2(kd, rng.bounce_dim(depth, rng.OFF_LIGHT_U)))
                        contrib = np.zeros((len(nee), 3))
                        start = 0
                        for k, g in smooth:
                            sl = slice(start, start + len(g))
                            wl = si.frame.subset(g).to_local(ls.wi[sl])
                            f = kinds[k].eval(si.row[g], si.wo_local[g], wl)
                            pb = kinds[k].pdf(si.row[g], si.wo_local[g], wl)
                            w = np.where(ls.delta[sl], 1.0, power_heuristic(ls.pdf[sl], pb))
                            contrib[sl] = f * ls.Le_over_pdf[sl] * w[:, None]
                            start += len(g)
                        contrib *= beta[nee]
                        live = np.nonzero(np.any(contrib > 0.0, axis=1))[0]
                if n_em and len(nee) and len(live):
                    with _Timer(st, "shadow"):
                        j = nee[live]
                        so = spawn_origin(si.p[j], si.ng[j], ls.wi[live], sc.extent)
                        occ = self.tracer.occluded(so, ls.wi[live], ls.dist[live])
                        st.rays["shadow"] += len(live)
                        vis = live[~occ]
                        L[idx[nee[vis]]] += contrib[vis]

            # BSDF sampling for the next direction.
            with _Timer(st, "bsdf_sampling"):
                u_lobe = rng.uniform(key, rng.bounce_dim(depth, rng.OFF_BSDF_LOBE))
                u2 = rng.uniform2(key, rng.bounce_dim(depth, rng.OFF_BSDF_U))
                for k, g in groups:
                    bs = kinds[k].sample(si.row[g], si.wo_local[g], u_lobe[g], u2[g])
                    wi_local[g], weight[g], bs_pdf[g], bs_delta[g], bs_eta[g] = (
                        bs.wi, bs.weight, bs.pdf, bs.delta, bs.eta)
                wi = si.frame.to_world(wi_local)
                beta = beta * weight
                eta = eta * bs_eta

            # Russian roulette once the path has rr_depth segments.
            with _Timer(st, "roulette"):
                bmax = np.max(beta, axis=1)
                alive = bmax > 0.0
                if depth + 1 >= integ.rr_depth:
                    q = np.minimum(bmax * eta * eta, 0.95)
                    alive &= rng.uniform(key, rng.bounce_dim(depth, rng.OFF_RR)) < q
                    beta = beta / np.where(q > 0.0, q, 1.0)[:, None]

            # Spawn the continuation rays and compact the live paths.
            with _Timer(st, "compact"):
                keep = np.nonzero(alive)[0]
                d = wi[keep]
                o = spawn_origin(si.p[keep], si.ng[keep], d, sc.extent)
                idx, key, beta, eta = idx[keep], key[keep], beta[keep], eta[keep]
                prev_pdf, prev_delta = bs_pdf[keep], bs_delta[keep]
                tmax = None
            depth += 1

    def _write_aovs(self, si, idx, aovs):
        albedo, normal, zdepth, shape = aovs
        kinds = self.scene.materials.kinds
        for k in range(len(kinds)):
            g = np.nonzero(si.kind == k)[0]
            if len(g):
                albedo[idx[g]] = kinds[k].albedo(si.row[g])
        normal[idx] = si.ns
        zdepth[idx] = self.scene.camera.depth(si.p)
        shape[idx] = si.shape
