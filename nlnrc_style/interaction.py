"""Surface interactions and light sampling: the components both integrators are built from.

Everything works on batches (n,) / (n, 3); the one-path reference integrator calls the same
functions with n = 1.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .frames import Frame
from .scene.emitters import (
    AreaEmitter,
    ConstantEmitter,
    DirectionalEmitter,
    EnvmapEmitter,
    PointEmitter,
    SpotEmitter,
    sample_area,
    sample_constant,
)
from .scene.model import FRAME_DISK, FRAME_SPHERE
from .tracing import HitBatch, offset_scale


@dataclass
class Interaction:
    """Surface hits of n rays (all valid).

    p : (n, 3) position ; ng : (n, 3) unit geometric normal (mesh orientation) ; ns : (n, 3) unit
    shading normal, flipped to the viewer's side for two-sided materials ; frame : shading frame ;
    wo : (n, 3) world direction to the viewer ; wo_local : (n, 3) ; tri, shape, material, kind,
    row, emitter : (n,) int ; t : (n,) distance from the ray origin.
    """

    p: np.ndarray
    ng: np.ndarray
    ns: np.ndarray
    frame: Frame
    wo: np.ndarray
    wo_local: np.ndarray
    tri: np.ndarray
    shape: np.ndarray
    material: np.ndarray
    kind: np.ndarray
    row: np.ndarray
    emitter: np.ndarray
    t: np.ndarray


def surface_interaction(scene, hits: HitBatch, d: np.ndarray) -> Interaction:
    """Build interactions for hit rays (``hits.tri >= 0`` everywhere) with unit directions d."""
    tri = hits.tri
    u = hits.u[:, None]
    v = hits.v[:, None]
    w = 1.0 - u - v
    P = scene.tri_p[tri]
    p = w * P[:, 0] + u * P[:, 1] + v * P[:, 2]
    ng = scene.tri_ng[tri]
    Nv = scene.tri_n[tri]
    ns = w * Nv[:, 0] + u * Nv[:, 1] + v * Nv[:, 2]
    shape = scene.tri_shape[tri]
    sph = scene.tri_sphere[tri]
    if np.any(sph):
        # Analytic spheres: the exact normal; the point stays on the traced triangle (see
        # kernels.path_kernels.surface: a projected point self-intersects when leaving inwards).
        c = scene.shape_center[shape[sph]]
        dirs = p[sph] - c
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        ns[sph] = dirs * scene.shape_flip[shape[sph]][:, None]
    ns /= np.linalg.norm(ns, axis=1, keepdims=True)
    wo = -d
    mat = scene.shape_material[shape]
    mt = scene.materials
    two = mt.twosided[mat]
    if np.any(two):
        back = two & (np.einsum("ij,ij->i", wo, ns) < 0.0)
        ns = np.where(back[:, None], -ns, ns)
    aniso = scene.mat_aniso[mat]
    dpdu = None
    if np.any(aniso):
        # The tangent rule of kernels.path_kernels.shading_basis (Mitsuba 3's dp/du per shape).
        kind = scene.shape_frame[shape]
        q = p - scene.shape_frame_origin[shape]
        dpdu = np.where((kind == FRAME_SPHERE)[:, None], np.cross(scene.shape_frame_axis[shape], q),
                        np.where((kind == FRAME_DISK)[:, None], q, scene.tri_dpdu[tri]))
    frame = Frame(ns, dpdu, aniso)
    return Interaction(p, ng, ns, frame, wo, frame.to_local(wo), tri, shape, mat, mt.mat_kind[mat],
                       mt.mat_row[mat], scene.tri_emitter[tri], hits.t)


def power_heuristic(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """MIS power heuristic a^2 / (a^2 + b^2), 0 where both are 0."""
    a2 = a * a
    s = a2 + b * b
    return np.where(s > 0.0, a2 / np.where(s > 0.0, s, 1.0), 0.0)


def env_mis_weight(prev_pdf: np.ndarray, prev_delta: np.ndarray, n_emitters: int, env=None,
                   d: np.ndarray | None = None) -> np.ndarray:
    """MIS weight of environment light reached by BSDF sampling along directions ``d`` (n, 3),
    against light sampling (the environment's density ``env.pdf(d)``, uniform on the sphere when
    no ``env`` is given, times the 1 / n_emitters selection); 1 after a delta lobe or at the
    camera. (n,)"""
    light = np.full(len(prev_pdf), 0.25 / np.pi) if env is None or d is None else env.pdf(d)
    return np.where(prev_delta, 1.0, power_heuristic(prev_pdf, light / n_emitters))


def emitter_pdf_area(scene, emitter: np.ndarray, t: np.ndarray, cos_l: np.ndarray) -> np.ndarray:
    """Solid-angle density with which light sampling would pick a point on area emitter ``emitter``
    seen at distance t with cosine cos_l (includes 1 / n_emitters)."""
    inv_area = scene.emitter_inv_area[emitter]
    return inv_area * t * t / np.maximum(np.abs(cos_l), 1e-300) / len(scene.emitters)


@dataclass
class LightSample:
    """Light samples for n shading points.

    wi : (n, 3) unit world direction to the light ; dist : (n,) shadow-ray length (inf for the
    environment) ; Le_over_pdf : (n, 3) emitted radiance / density (0 if the sample failed) ;
    pdf : (n,) solid-angle density (0 for delta lights) ; delta : (n,) bool.
    """

    wi: np.ndarray
    dist: np.ndarray
    Le_over_pdf: np.ndarray
    pdf: np.ndarray
    delta: np.ndarray


def sample_lights(scene, p: np.ndarray, u_select: np.ndarray, u2: np.ndarray) -> LightSample:
    """Pick one emitter uniformly per point and sample it (area: uniform by area, one-sided)."""
    n = len(p)
    ne = len(scene.emitters)
    wi = np.zeros((n, 3))
    wi[:, 2] = 1.0
    dist = np.zeros(n)
    le = np.zeros((n, 3))
    pdf = np.zeros(n)
    delta = np.zeros(n, bool)
    sel = np.minimum((u_select * ne).astype(np.int64), ne - 1)
    u_re = u_select * ne - sel  # reuse the leftover of the selection variate
    for ei, em in enumerate(scene.emitters):
        idx = np.nonzero(sel == ei)[0] if ne > 1 else np.arange(n)
        if len(idx) == 0:
            continue
        if isinstance(em, AreaEmitter):
            q, nq, _ = sample_area(em, scene.tri_p, scene.tri_ng, u_re[idx], u2[idx])
            dv = q - p[idx]
            d2 = np.einsum("ij,ij->i", dv, dv)
            dd = np.sqrt(d2)
            w = dv / np.where(dd > 0.0, dd, 1.0)[:, None]
            cos_l = -np.einsum("ij,ij->i", w, nq)
            ok = (cos_l > 0.0) & (dd > 0.0)
            pd = np.where(ok, d2 / np.where(ok, cos_l, 1.0) / (em.area * ne), 0.0)
            # Shorten the shadow ray so it ends in front of the emitter's plane whatever the shift
            # of its origin (see kernels.path_kernels.sample_emitter).
            clear = 4.0 * offset_scale(q, scene.extent) + 2.0 * offset_scale(p[idx], scene.extent)
            dist[idx] = dd - clear / np.where(ok, cos_l, 1.0)
            wi[idx] = w
            le[idx] = np.where(ok[:, None], em.radiance / np.where(ok, pd, 1.0)[:, None], 0.0)
            pdf[idx] = pd
        elif isinstance(em, ConstantEmitter):
            w, pd = sample_constant(u2[idx])
            wi[idx] = w
            dist[idx] = np.inf
            pdf[idx] = pd / ne
            le[idx] = em.radiance / (pd / ne)[:, None]
        elif isinstance(em, EnvmapEmitter):
            w, pd = em.sample(u2[idx])
            ok = pd > 0.0
            wi[idx] = w
            dist[idx] = np.inf
            pdf[idx] = pd / ne
            le[idx] = np.where(ok[:, None], em.eval(w) / np.where(ok, pd / ne, 1.0)[:, None], 0.0)
        elif isinstance(em, DirectionalEmitter):
            wi[idx] = -em.direction
            dist[idx] = np.inf
            le[idx] = em.irradiance * ne
            delta[idx] = True
        elif isinstance(em, (PointEmitter, SpotEmitter)):
            dv = em.position - p[idx]
            d2 = np.einsum("ij,ij->i", dv, dv)
            dd = np.sqrt(d2)
            ok = dd > 0.0
            wi[idx] = dv / np.where(ok, dd, 1.0)[:, None]
            dist[idx] = dd
            s = ne / np.where(ok, d2, 1.0)
            if isinstance(em, SpotEmitter):
                s = s * em.falloff(-wi[idx] @ em.axis)
            le[idx] = np.where(ok[:, None], em.intensity * s[:, None], 0.0)
            delta[idx] = True
    return LightSample(wi, dist, le, pdf, delta)
