"""Named argument bundles of the compiled kernels.

Scene arrays and path state reach the kernels as named tuples (numba types them field by field),
built by name on the Python side and read by name in the kernels. A kernel takes the arrays
out of a bundle once, at its top: taking an array out of a tuple inside the per-ray loop, or
passing it to a call, updates its reference count on every ray (atomic operations on cache lines
that both worker threads share; on the benchmark's Cornell box that was a fifth of the shading
time), so the per-ray device functions take the arrays themselves and are inlined.
"""

from __future__ import annotations

from typing import NamedTuple

import numpy as np


class Geo(NamedTuple):
    """Triangles, shapes and the two material arrays the interaction needs.

    tri_p, tri_n (T, 3, 3) vertex positions and normals ; tri_ng (T, 3) unit geometric normal ;
    tri_shape (T,) ; tri_sphere, tri_flat (T,) bool ; tri_emitter (T,) emitter index or -1 ;
    tri_dpdu (T, 3) ; shape_center (S, 3), shape_radius (S,), shape_flip (S,) +-1 (analytic
    spheres) ; shape_material (S,) ; shape_frame (S,) FRAME_* code, shape_frame_origin,
    shape_frame_axis (S, 3) (tangent frames) ; mat_twosided, mat_aniso (M,) bool."""

    tri_p: np.ndarray
    tri_n: np.ndarray
    tri_ng: np.ndarray
    tri_shape: np.ndarray
    tri_sphere: np.ndarray
    shape_center: np.ndarray
    shape_radius: np.ndarray
    shape_flip: np.ndarray
    shape_material: np.ndarray
    mat_twosided: np.ndarray
    tri_emitter: np.ndarray
    tri_flat: np.ndarray
    tri_dpdu: np.ndarray
    shape_frame: np.ndarray
    shape_frame_origin: np.ndarray
    shape_frame_axis: np.ndarray
    mat_aniso: np.ndarray


class Lights(NamedTuple):
    """Emitters for light sampling: em_type (E,) EM_* code ; em_radiance (E, 3) radiance or point
    intensity (an area light's mean when textured) ; em_pos (E, 10): an area light's radiance
    texture [0] (-1: none; an index of the Textures tables), a point or spot light's position
    [0:3] (a directional light's unit direction towards it), a spot's unit axis [3:6], cos
    cutoff [6], cos beam width [7], cutoff [8] (radians) and 1 / (cutoff - beam width) [9] ;
    em_area (E,) ; em_tri_start, em_tri_count (E,) range of an area emitter's triangles in
    em_tris (all area emitters' triangles) with em_cdf their normalised area CDF."""

    em_type: np.ndarray
    em_radiance: np.ndarray
    em_pos: np.ndarray
    em_area: np.ndarray
    em_tri_start: np.ndarray
    em_tri_count: np.ndarray
    em_tris: np.ndarray
    em_cdf: np.ndarray
    #: The environment map's texels, sampling CDFs and frame (kernels.env_kernels; dummies when
    #: the scene has none).
    env_img: np.ndarray
    env_cdf: np.ndarray
    env_meta: np.ndarray
    #: (meta, data, tri_uv, uv_kind, to_object, tri_shape) of the Textures tables, for the area
    #: lights with a radiance texture (texture_kernels.emitted).
    etex: tuple


class Textures(NamedTuple):
    """The scene's textures and what reads them (layouts in kernels.texture_kernels): mat_tex (M, 4)
    each material's range of ``bind`` and more ; bind (B, BIND) textured parameters ; meta (X, META) ;
    data float32 texels ; tri_uv (T, 3, 2) vertex texture coordinates ; uv_kind (S,) UV_* rule ;
    to_object (S, 12) world-to-object maps ; tri_shape (T,)."""

    mat_tex: np.ndarray
    bind: np.ndarray
    meta: np.ndarray
    data: np.ndarray
    tri_uv: np.ndarray
    uv_kind: np.ndarray
    to_object: np.ndarray
    tri_shape: np.ndarray


class Materials(NamedTuple):
    """BSDF tables: code (M,) BSDF kind ; prm (M', NPARAM) parameters ; smooth (M,) bool, True where
    light sampling can contribute (not purely delta) ; albedo (M, 3) for the AOV and the cache ;
    tex the textures.

    A textured material's parameters at a hit live in a row of their own: ``prm`` may have more
    rows than there are materials (the fused kernels' scratch row M, see :meth:`with_scratch`),
    and the tables of a batch's textured hits (kernels.texture_kernels.texture_rows) extend all
    four tables, indexed by each vertex's row instead of its material."""

    code: np.ndarray
    prm: np.ndarray
    smooth: np.ndarray
    albedo: np.ndarray
    tex: Textures

    @property
    def textured(self) -> bool:
        """True when some material has a texture."""
        return len(self.tex.bind) > 0

    def with_scratch(self) -> "Materials":
        """These tables with three more (scratch) rows of ``prm``, for a fused kernel that writes a
        textured hit's row there, and a blend's textured nested rows after it (one set per
        thread: the fused kernels run serially). Always a new,
        writable ``prm``, so the kernel compiles the same whether the scene's tables are
        writable or not (arrays a Ray worker receives are read-only)."""
        return self._replace(prm=np.concatenate([self.prm, np.zeros((3, self.prm.shape[1]))]))


class RawHits(NamedTuple):
    """Embree's hits as they come: geom, prim (n,) int32 (-1: miss), u, v, t (n,) float32."""

    geom: np.ndarray
    prim: np.ndarray
    u: np.ndarray
    v: np.ndarray
    t: np.ndarray


class PathArrays(NamedTuple):
    """The live state of a part's paths, compacted in place by the fused kernels (rows [0, n)).

    d (n, 3) float64 direction ; o32, d32 (n, 3) float32 ray of the next intersection ; beta (n, 3)
    throughput ; eta (n,) relative IOR product ; prev_pdf (n,) solid-angle pdf of the last BSDF
    sample ; prev_delta (n,) bool ; key (n,) uint64 random stream ; idx (n,) row of the radiance
    accumulator ; root (n,) tree root (film sample) ; ref (n,) per-path block reference (-1: none)."""

    d: np.ndarray
    o32: np.ndarray
    d32: np.ndarray
    beta: np.ndarray
    eta: np.ndarray
    prev_pdf: np.ndarray
    prev_delta: np.ndarray
    key: np.ndarray
    idx: np.ndarray
    root: np.ndarray
    ref: np.ndarray


class ShadowRays(NamedTuple):
    """Shadow rays written compacted by the fused kernels: so32, sd32 (n, 3) float32 origin and
    direction, st32 (n,) float32 tmax, s_idx (n,) row of the accumulator, contrib (n, 3) radiance
    added when the ray is not blocked."""

    so32: np.ndarray
    sd32: np.ndarray
    st32: np.ndarray
    s_idx: np.ndarray
    contrib: np.ndarray


class Aovs(NamedTuple):
    """First-hit AOV sinks, one row per film sample: albedo (n, 3), normal (n, 3), depth (n,)
    camera-space z, shape (n,) int64 (-1: miss)."""

    albedo: np.ndarray
    normal: np.ndarray
    depth: np.ndarray
    shape: np.ndarray


def path_arrays(m: int) -> PathArrays:
    """Uninitialised :class:`PathArrays` of m rows."""
    return PathArrays(np.empty((m, 3)), np.empty((m, 3), np.float32), np.empty((m, 3), np.float32), np.empty((m, 3)),
                      np.empty(m), np.empty(m), np.empty(m, np.bool_), np.empty(m, np.uint64),
                      np.empty(m, np.int64), np.empty(m, np.int64), np.empty(m, np.int64))


def shadow_rays(m: int) -> ShadowRays:
    """Uninitialised :class:`ShadowRays` of m rows."""
    return ShadowRays(np.empty((m, 3), np.float32), np.empty((m, 3), np.float32), np.empty(m, np.float32),
                      np.empty(m, np.int64), np.empty((m, 3)))


def aovs(n: int) -> Aovs:
    """Zeroed AOV sinks for n film samples (shape -1)."""
    return Aovs(np.zeros((n, 3)), np.zeros((n, 3)), np.zeros(n), np.full(n, -1, np.int64))
