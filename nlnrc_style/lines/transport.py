"""Event-preserving continuation of auxiliary paths (supplemental S1.1, S1.4, S1.5).

A base path vertex scattered by a known event (its lobe, and for glossy lobes the microfacet
half-vector implied by its two directions). An auxiliary vertex - the corresponding vertex of an
image-space-offset path - continues by *the same event* rather than by a fresh sample:

* glossy (microfacet) reflection / transmission: the base half-vector ``h`` is written in a local
  basis ``(n, t1, t2)`` at the base vertex and rebuilt with the same coefficients in the
  corresponding basis at the auxiliary vertex (this keeps the tilt ``c = h . n`` exactly and
  identifies the azimuth through the change of frame); the auxiliary direction to the viewer is
  then reflected about, or refracted through, the rebuilt half-vector;
* delta reflection / transmission: the same branch about the auxiliary shading normal (Fresnel is
  never re-decided);
* diffuse: the base outgoing direction rotated by the minimal rotation taking the base shading
  normal to the auxiliary one.

Conventions (all arrays float64, directions unit length, no units other than radians):

* ``v`` is the direction from a vertex *to the viewer* (minus the incoming ray direction), ``wo``
  the direction the path leaves in.
* Shading normals may be passed facing either side. Every rule first orients each normal to the
  viewer's side, ``n_v = n`` if ``v . n >= 0`` else ``-n`` (separately at the base and at each
  auxiliary vertex), and works with ``n_v`` only. Base and auxiliary vertices are therefore
  matched by "the side the viewer is on", which is what the caller's normals cannot get wrong.
* ``eta`` is the event's relative index of refraction: the IOR on the ``wo`` side over the IOR on
  the viewer's side (so ``eta > 1`` going into glass). It is ignored by reflection and diffuse
  lobes.
* Half-vectors are always oriented to the viewer's side: reflection ``h = normalize(v + wo)``,
  transmission the generalised half-vector ``h = normalize(v + eta wo)``, each flipped if needed so
  that ``h . n_v >= 0``.
* ``ok`` is False where the auxiliary continuation is not a valid instance of the base event; the
  returned direction is then the zero vector and must not be used.
"""

from __future__ import annotations

import numpy as np

from nlnrc_style.frames import coordinate_system
from nlnrc_style.kernels.bsdf_kernels import (
    LOBE_DELTA_R,
    LOBE_DELTA_T,
    LOBE_DIFFUSE,
    LOBE_GLOSSY_R,
    LOBE_GLOSSY_T,
)

#: A tangent projection (of ``v`` or ``s``) shorter than this counts as parallel to the normal.
PARALLEL_EPS = 1e-9
#: ``|v + wo|`` (or ``|v + eta wo|``) below this: the half-vector is undefined (grazing / index
#: matched); the normal is used instead.
HALF_EPS = 1e-12
#: Normals with ``1 + n_base . n_aux`` below this are treated as antiparallel (no minimal rotation).
ANTIPARALLEL_EPS = 1e-9

# Frame kinds, compared between the base and the auxiliary vertex (a change makes ok False).
_FRAME_TANGENT, _FRAME_VIEW, _FRAME_FIXED = 0, 1, 2


def _dot(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot product over the last axis: (..., 3) x (..., 3) -> (...)."""
    return np.einsum("...i,...i->...", a, b)


def _unit(a: np.ndarray, eps: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
    """``(a / |a|, |a| > eps)`` over the last axis; rows at or below ``eps`` become zero."""
    length = np.sqrt(_dot(a, a))
    good = length > eps
    return a / np.where(good, length, 1.0)[..., None] * good[..., None], good


def _orient(n: np.ndarray, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(n_v, v . n)``: the normal flipped to the viewer's side (exact sign flip) and the raw cosine."""
    cos = _dot(v, n)
    return np.where((cos < 0.0)[..., None], -n, n), cos


def _local_frame(n: np.ndarray, v: np.ndarray, s: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Tangents ``(t1, t2)`` of the basis ``(n, t1, t2)`` (right-handed, ``t2 = n x t1``) and its kind.

    n, v : (..., 3) unit normal (already on the viewer's side) and direction to the viewer.
    s : (..., 3) shading tangent or None. With ``s``: ``t1`` is ``s`` projected on the tangent plane
    (the material's anisotropy frame, S23). Without it (or where ``s`` is parallel to ``n``): ``t1``
    is ``v`` projected on the tangent plane (the view-oriented basis), and where ``v`` is parallel to
    ``n`` too, the fixed branchless basis of ``nlnrc_style.frames.coordinate_system``.
    Returns t1, t2 (..., 3) and kind (...) int8 in {_FRAME_TANGENT, _FRAME_VIEW, _FRAME_FIXED}.
    """
    t_view, good_view = _unit(v - _dot(v, n)[..., None] * n, PARALLEL_EPS)
    t_fixed = coordinate_system(n.reshape(-1, 3))[0].reshape(n.shape)
    t1 = np.where(good_view[..., None], t_view, t_fixed)
    kind = np.where(good_view, _FRAME_VIEW, _FRAME_FIXED).astype(np.int8)
    if s is not None:
        t_tan, good_tan = _unit(s - _dot(s, n)[..., None] * n, PARALLEL_EPS)
        t1 = np.where(good_tan[..., None], t_tan, t1)
        kind = np.where(good_tan, _FRAME_TANGENT, kind).astype(np.int8)
    return t1, np.cross(n, t1), kind


def _refract(v: np.ndarray, h: np.ndarray, eta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Refract the incoming ray ``-v`` through the interface normal ``h`` (on the viewer's side).

    v, h : (..., 3) unit; eta (...) relative IOR (transmitted side over viewer side).
    Returns the transmitted direction (..., 3) and ``valid`` (...): False on total internal
    reflection, when ``v . h <= 0`` (the interface is seen from behind) or ``eta`` is not > 0.
    """
    cos_i = _dot(v, h)
    eta_ok = np.isfinite(eta) & (eta > 0.0)
    inv = 1.0 / np.where(eta_ok, eta, 1.0)
    sin2_t = (1.0 - cos_i * cos_i) * inv * inv
    valid = eta_ok & (cos_i > 0.0) & (sin2_t <= 1.0)
    cos_t = np.sqrt(np.maximum(1.0 - sin2_t, 0.0))
    t = -v * inv[..., None] + (cos_i * inv - cos_t)[..., None] * h
    return t, valid


def _reflect(v: np.ndarray, h: np.ndarray) -> np.ndarray:
    """Mirror ``v`` about ``h``: ``2 (v . h) h - v`` over the last axis."""
    return 2.0 * _dot(v, h)[..., None] * h - v


def continue_directions(
    v_base: np.ndarray,
    wo_base: np.ndarray,
    n_base: np.ndarray,
    lobe: np.ndarray,
    eta: np.ndarray,
    v_aux: np.ndarray,
    n_aux: np.ndarray,
    s_base: np.ndarray | None = None,
    s_aux: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Outgoing directions of ``k`` auxiliary vertices that repeat the base vertex's scattering event.

    Parameters (m base vertices, k auxiliary vertices each; see the module docstring for conventions)
    v_base : (m, 3) unit direction from the base vertex to the viewer.
    wo_base : (m, 3) unit direction the base path left in.
    n_base : (m, 3) unit base shading normal, either side.
    lobe : (m,) int lobe code of ``nlnrc_style.kernels.bsdf_kernels`` (LOBE_NONE ... LOBE_DELTA_T).
    eta : (m,) relative IOR of the event (wo side over viewer side); used by the T lobes only.
    v_aux : (m, k, 3) unit directions from the auxiliary vertices to the viewer.
    n_aux : (m, k, 3) unit auxiliary shading normals, either side.
    s_base, s_aux : (m, 3) and (m, k, 3) shading tangents, or both None. Given, glossy half-vectors
        keep their coefficients ``(c, s cos alpha, s sin alpha)`` in the tangent frame
        ``(n, s_perp, n x s_perp)`` (anisotropic rule, S23); None, in the view-oriented frame
        ``(n, v_perp, n x v_perp)`` (isotropic rule, S1.4). ``v_perp``/``s_perp``: the projection on
        the tangent plane, normalised; a projection shorter than ``PARALLEL_EPS`` falls back (tangent
        -> view -> a fixed basis of ``n``).

    Returns
    wo_aux : (m, k, 3) unit auxiliary outgoing directions (zero where not ok).
    ok : (m, k) bool. False for LOBE_NONE (or any unknown code) and where
        - reflection (glossy or delta) does not leave on the viewer's side of the auxiliary surface
          (``wo_aux . n_v <= 0``) or the auxiliary viewer is exactly in its tangent plane;
        - transmission (glossy or delta) hits total internal reflection, does not leave on the far
          side (``wo_aux . n_v >= 0``), or ``eta`` is not a finite number > 0;
        - glossy: the rebuilt half-vector faces away from the auxiliary viewer (``v_aux . h' <= 0``),
          or the base and auxiliary frames are of different kinds (e.g. one view-oriented, the other
          the fixed fallback because its viewer is along the normal);
        - diffuse: the viewer-side normals are (nearly) antiparallel, or ``wo_aux`` is not strictly on
          the same side of the auxiliary surface as ``wo_base`` of the base surface.

    Exactness: where ``v_aux == v_base`` and ``n_aux == n_base`` exactly (and ``s_aux == s_base``
    when given; for diffuse events only the viewer-side normals are compared) ``wo_aux`` is
    ``wo_base`` bit for bit, and ``ok`` is the side test above applied to ``wo_base``.
    """
    v_base, wo_base, n_base, v_aux, n_aux = (np.asarray(a, dtype=np.float64)
                                             for a in (v_base, wo_base, n_base, v_aux, n_aux))
    lobe = np.asarray(lobe)
    eta = np.asarray(eta, dtype=np.float64)
    if v_base.ndim != 2 or v_base.shape[1] != 3:
        raise ValueError(f"v_base must have shape (m, 3), got {v_base.shape}")
    m = v_base.shape[0]
    if v_aux.ndim != 3 or v_aux.shape[0] != m or v_aux.shape[2] != 3:
        raise ValueError(f"v_aux must have shape ({m}, k, 3), got {v_aux.shape}")
    k = v_aux.shape[1]
    for name, a, shape in (("wo_base", wo_base, (m, 3)), ("n_base", n_base, (m, 3)), ("lobe", lobe, (m,)),
                           ("eta", eta, (m,)), ("n_aux", n_aux, (m, k, 3))):
        if a.shape != shape:
            raise ValueError(f"{name} must have shape {shape}, got {a.shape}")
    if (s_base is None) != (s_aux is None):
        raise ValueError("s_base and s_aux must be given together, got only "
                         f"{'s_base' if s_aux is None else 's_aux'}")
    if s_base is not None:
        s_base = np.asarray(s_base, dtype=np.float64)
        s_aux = np.asarray(s_aux, dtype=np.float64)
        if s_base.shape != (m, 3) or s_aux.shape != (m, k, 3):
            raise ValueError(f"s_base / s_aux must have shapes ({m}, 3) / ({m}, {k}, 3), "
                             f"got {s_base.shape} / {s_aux.shape}")

    # Base quantities broadcast against the k auxiliaries: (m, 1, ...).
    vb, wob, sb = v_base[:, None, :], wo_base[:, None, :], None if s_base is None else s_base[:, None, :]
    lob, etab = lobe[:, None], eta[:, None]
    nbv, _ = _orient(n_base[:, None, :], vb)
    nav, cos_a = _orient(n_aux, v_aux)

    is_gr, is_gt = lob == LOBE_GLOSSY_R, lob == LOBE_GLOSSY_T
    is_dr, is_dt, is_diff = lob == LOBE_DELTA_R, lob == LOBE_DELTA_T, lob == LOBE_DIFFUSE
    is_t = is_gt | is_dt
    is_glossy = is_gr | is_gt
    wo = np.zeros((m, k, 3))
    valid = np.zeros((m, k), dtype=bool)  # computation flags (TIR, facet side, frames, antiparallel)

    # Glossy: base half-vector -> coefficients in the base frame -> rebuilt in the auxiliary frame.
    if np.any(is_glossy):
        h_raw = vb + np.where(is_gt[..., None], etab[..., None], 1.0) * wob
        h, h_good = _unit(h_raw, HALF_EPS)
        h = np.where(h_good[..., None], h, nbv)
        h = np.where((_dot(h, nbv) < 0.0)[..., None], -h, h)
        t1b, t2b, kind_b = _local_frame(nbv, vb, sb)
        t1a, t2a, kind_a = _local_frame(nav, v_aux, s_aux)
        c, a1, a2 = _dot(h, nbv), _dot(h, t1b), _dot(h, t2b)
        h_aux, _ = _unit(c[..., None] * nav + a1[..., None] * t1a + a2[..., None] * t2a)
        facet = (_dot(v_aux, h_aux) > 0.0) & (kind_a == kind_b)
        refl = _reflect(v_aux, h_aux)
        refr, refr_ok = _refract(v_aux, h_aux, np.broadcast_to(etab, (m, k)))
        wo = np.where(is_gr[..., None], refl, np.where(is_gt[..., None], refr, wo))
        valid |= (is_gr & facet) | (is_gt & facet & refr_ok)

    # Delta: the same branch about the auxiliary viewer-side normal.
    if np.any(is_dr | is_dt):
        refr, refr_ok = _refract(v_aux, nav, np.broadcast_to(etab, (m, k)))
        wo = np.where(is_dr[..., None], _reflect(v_aux, nav), np.where(is_dt[..., None], refr, wo))
        valid |= is_dr | (is_dt & refr_ok)

    # Diffuse: Rodrigues rotation taking nbv to nav, R w = c w + a x w + a (a . w) / (1 + c), a = nbv x nav.
    if np.any(is_diff):
        axis = np.cross(nbv, nav)
        cos_n = _dot(nbv, nav)
        one_c = 1.0 + cos_n
        not_anti = one_c > ANTIPARALLEL_EPS
        wob_k = np.broadcast_to(wob, (m, k, 3))
        rot = (cos_n[..., None] * wob_k + np.cross(axis, wob_k)
               + axis * (_dot(axis, wob_k) / np.where(not_anti, one_c, 1.0))[..., None])
        wo = np.where(is_diff[..., None], rot, wo)
        valid |= is_diff & not_anti

    wo, _ = _unit(wo)

    # Exact zero offsets reproduce the base direction bit for bit (and skip the computation flags).
    same_n = np.all(nav == nbv, axis=-1)
    same = same_n & np.all(v_aux == vb, axis=-1)
    if s_aux is not None:
        same &= np.all(s_aux == sb, axis=-1)
    same = np.where(is_diff, same_n, same)
    wo = np.where(same[..., None], np.broadcast_to(wob, (m, k, 3)), wo)
    valid |= same

    # Side tests on the final direction.
    cos_wo = _dot(wo, nav)
    refl_side = (is_gr | is_dr) & (cos_wo > 0.0) & (cos_a != 0.0)
    eta_ok = np.isfinite(etab) & (etab > 0.0)
    trans_side = is_t & (cos_wo < 0.0) & (cos_a != 0.0) & eta_ok
    cos_wob = _dot(wob, nbv)
    diff_side = is_diff & (np.sign(cos_wo) == np.sign(cos_wob)) & (cos_wob != 0.0)
    ok = valid & (refl_side | trans_side | diff_side)
    wo = np.where(ok[..., None], wo, 0.0)
    return wo, ok
