"""One-path-at-a-time reference path tracer, for parity tests against the wavefront one.

It follows each camera path to its end before starting the next, with plain Python control
flow, and shares only the components (BSDFs, emitters, interactions, random numbers) with the
wavefront integrator. Slow: use it on tiny images.
"""

from __future__ import annotations

import numpy as np

from .. import rng
from ..interaction import emitter_pdf_area, env_mis_weight, power_heuristic, sample_lights, surface_interaction
from ..tracing import spawn_origin


def _radiance(scene, tracer, o, d, tmax, key) -> np.ndarray:
    """Radiance of one camera path; o, d : (1, 3), key : (1,) uint64. Returns (3,)."""
    integ = scene.integrator
    max_depth = integ.depth_bound
    L = np.zeros(3)
    beta = np.ones(3)
    eta = 1.0
    prev_pdf, prev_delta = 1.0, True
    n_em = len(scene.emitters)
    for depth in range(max_depth):
        hits = tracer.intersect(o, d, tmax)
        visible = not (integ.hide_emitters and depth == 0)
        if hits.tri[0] < 0:
            if scene.env is not None and visible:
                dd = np.asarray(d, np.float64).reshape(1, 3)
                w = env_mis_weight(np.array([prev_pdf]), np.array([prev_delta]), n_em, scene.env, dd)[0]
                L += beta * scene.env.eval(dd)[0] * w
            break
        si = surface_interaction(scene, hits, d)
        e = si.emitter[0]
        if e >= 0 and visible:
            cos_l = float(si.wo[0] @ si.ns[0])
            if cos_l > 0.0:
                w = 1.0 if prev_delta else power_heuristic(
                    np.array([prev_pdf]), emitter_pdf_area(scene, si.emitter, si.t, np.array([cos_l])))[0]
                L += beta * scene.emitter_radiance[e] * w
        if depth + 1 >= max_depth:
            break
        kind = scene.materials.kinds[si.kind[0]]
        if n_em and kind.smooth_table[si.row[0]]:
            ls = sample_lights(scene, si.p, rng.uniform(key, rng.bounce_dim(depth, rng.OFF_LIGHT_SELECT)),
                               rng.uniform2(key, rng.bounce_dim(depth, rng.OFF_LIGHT_U)))
            wl = si.frame.to_local(ls.wi)
            f = kind.eval(si.row, si.wo_local, wl)[0]
            pb = kind.pdf(si.row, si.wo_local, wl)
            w = 1.0 if ls.delta[0] else power_heuristic(ls.pdf, pb)[0]
            c = beta * f * ls.Le_over_pdf[0] * w
            if np.any(c > 0.0):
                so = spawn_origin(si.p, si.ng, ls.wi, scene.extent)
                if not tracer.occluded(so, ls.wi, ls.dist)[0]:
                    L += c
        bs = kind.sample(si.row, si.wo_local, rng.uniform(key, rng.bounce_dim(depth, rng.OFF_BSDF_LOBE)),
                         rng.uniform2(key, rng.bounce_dim(depth, rng.OFF_BSDF_U)))
        beta = beta * bs.weight[0]
        eta *= bs.eta[0]
        if beta.max() <= 0.0:
            break
        if depth + 1 >= integ.rr_depth:
            q = min(beta.max() * eta * eta, 0.95)
            if rng.uniform(key, rng.bounce_dim(depth, rng.OFF_RR))[0] >= q:
                break
            beta = beta / q
        d = si.frame.to_world(bs.wi)
        o = spawn_origin(si.p, si.ng, d, scene.extent)
        tmax = None
        prev_pdf, prev_delta = bs.pdf[0], bool(bs.delta[0])
    return L


def render_reference_paths(scene, tracer, flat: np.ndarray, spp: int, seed: int = 0) -> np.ndarray:
    """Radiance (n, 3) of the camera paths with flat sample indices ``flat`` (pixel * spp + sample).
    Untextured scenes only: it evaluates each material's constant row."""
    if scene.textured or scene.perturbed or np.any(scene.em_pos[scene.em_type == 0, 0] >= 0):
        raise ValueError("the one-path reference tracer does not look textures up (a textured material, "
                         "a bump or normal map or a textured area light)")
    cam = scene.camera
    out = np.zeros((len(flat), 3))
    for i, f in enumerate(flat):
        pixel = np.array([f // spp])
        key = rng.path_keys(seed, pixel, np.array([f % spp]))
        s = cam.film_points(pixel, rng.uniform(key, rng.DIM_FILM_X), rng.uniform(key, rng.DIM_FILM_Y))
        fx, fy = s[:, 0] / scene.width, s[:, 1] / scene.height
        lens = rng.uniform2(key, rng.DIM_LENS_X) if cam.aperture_radius > 0 else None
        o, d, tmax = cam.generate_rays(fx, fy, lens)
        out[i] = _radiance(scene, tracer, o, d, tmax, key)
    return out
