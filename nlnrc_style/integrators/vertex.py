"""Vertices: the interactions of a batch, their records, and theta built from them.

Every vertex kind (a BSDF hit, a light-sampled emitter point, a cache record) becomes a
:class:`VertexRecords`, built by :func:`hit_records` or :func:`emitter_records`, and theta is read
from records by one table (:meth:`VertexRecords.theta`), so the path tree, the cache's training
and its cached render see the same values for the same vertex.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

import numpy as np

from ..kernels import path_kernels as K
from ..kernels import texture_kernels as TK
from ..styles.base import RESERVED_THETA_FIELDS, Theta

# Theta field -> the VertexRecords attribute that holds it (first_hit is derived from depth).
THETA_COLUMN = {"position": "p", "normal": "normal", "wo": "wo", "uv": "uv", "shape_id": "shape",
                "material_id": "material", "depth": "depth", "occurrence": "occurrence", "flags": "flags",
                "pixel": "pixel", "aux_frame": "aux", "lifted_s": "lifted_s"}
#: What a cache record always holds (the network's inputs and the style's bookkeeping).
CACHE_COLUMNS = frozenset({"p", "normal", "wo", "roughness", "albedo", "depth", "material", "shape", "flags",
                           "pixel", "occurrence", "emission"})


@dataclass
class Vertices:
    """The interactions of the n rows of a batch (kernels.path_kernels.interact_terms).

    tri, u, v, t : (n,) hit triangle (-1: miss), barycentrics, distance ; d : (n, 3) incoming ray
    direction ; p, ng : (n, 3) ; frame : (n, 3, 3) shading frame (s, t, n) rows ; wo_l : (n, 3)
    local direction to the viewer ; mat, shape, emit : (n,) (-1: none) ; le : (n, 3) emission seen
    (0 when not counted) ; w_b : (n,) its BSDF-sampling MIS weight ; depth : int."""

    tri: np.ndarray
    u: np.ndarray
    v: np.ndarray
    t: np.ndarray
    d: np.ndarray
    p: np.ndarray
    ng: np.ndarray
    frame: np.ndarray
    wo_l: np.ndarray
    mat: np.ndarray
    shape: np.ndarray
    emit: np.ndarray
    le: np.ndarray
    w_b: np.ndarray
    depth: int
    #: (n,) each vertex's row of ``mats`` (its material's, or its own when textured) and the
    #: tables it indexes (kernels.bundles.Materials); None: the material and the scene's tables.
    row: np.ndarray | None = None
    mats: object | None = None

    def __len__(self) -> int:
        return len(self.mat)

    def rows_of(self, mat: np.ndarray) -> np.ndarray:
        """The parameter rows of the vertices where ``mat`` (n,) (the vertices' materials, -1
        where a stage must skip the vertex) is >= 0, -1 elsewhere: what the kernels take in place
        of the material."""
        if self.row is None or self.row is self.mat:
            return mat
        return np.where(mat >= 0, self.row, -1)


@dataclass
class VertexRecords:
    """Vertices as styles and the cache see them; one row per vertex, unbuilt columns None.

    p, normal, wo : (n, 3) position, shading normal (facing the viewer for two-sided materials),
    unit direction to the previous vertex ; roughness : (n,) ; albedo : (n, 3) ; depth : (n,) int ;
    material, shape : (n,) int ; flags : (n,) int, the path state written by *earlier* vertices ;
    pixel : (n, 2) camera image coordinate in pixels ; occurrence : (n,) int, times the vertex's
    material occurs on the branch, this vertex included ; uv : (n, 2) ; emission : (n, 3) radiance
    the vertex emits towards wo (part of I(v))."""

    p: np.ndarray | None = None
    normal: np.ndarray | None = None
    wo: np.ndarray | None = None
    roughness: np.ndarray | None = None
    albedo: np.ndarray | None = None
    depth: np.ndarray | None = None
    material: np.ndarray | None = None
    shape: np.ndarray | None = None
    flags: np.ndarray | None = None
    pixel: np.ndarray | None = None
    occurrence: np.ndarray | None = None
    uv: np.ndarray | None = None
    emission: np.ndarray | None = None
    #: Auxiliary-path frames of feature lines (lines.frames.AuxView), attached by the vertex
    #: tests that read them.
    aux: object | None = None
    #: Lifted image coordinate of tone (n, 2) pixels, the inversion method code (n,) int8
    #: (kernels.tone_fit) and whether it extrapolated (n,) bool (tone.lift.Lifter).
    lifted_s: np.ndarray | None = None
    lift_method: np.ndarray | None = None
    lift_extrapolated: np.ndarray | None = None

    #: Number of vertices (needed when no column is built); None: the length of a column.
    n: int | None = None

    def __len__(self):
        if self.n is not None:
            return self.n
        for a in self._columns():
            if a is not None:
                return len(a)
        return 0

    def _columns(self):
        return tuple(getattr(self, f.name) for f in fields(self) if f.name != "n")

    def take(self, idx) -> "VertexRecords":
        idx = np.asarray(idx)
        n = int(idx.sum()) if idx.dtype == bool else len(idx)
        return VertexRecords(*(None if a is None else a[idx] for a in self._columns()), n=n)

    @staticmethod
    def concat(parts: list["VertexRecords"]) -> "VertexRecords":
        cols = list(zip(*(r._columns() for r in parts), strict=True))
        return VertexRecords(*(None if c[0] is None else np.concatenate(c) for c in cols),
                             n=sum(len(r) for r in parts))

    def theta_value(self, f: str):
        """Theta field ``f`` of every row. Raises on a reserved field (not built yet), an
        unknown one, or one these records were built without."""
        if f == "first_hit":
            return self.depth == 0
        col = THETA_COLUMN.get(f)
        if col is None:
            if f in RESERVED_THETA_FIELDS:
                raise ValueError(f"theta field {f!r} is reserved and not built yet")
            raise ValueError(f"unknown theta field {f!r}")
        a = getattr(self, col)
        if a is None:
            raise ValueError(f"theta field {f!r} was not built for these vertices (declare it in the style's needs)")
        return a

    def theta(self, needs) -> Theta:
        """Theta with exactly the fields ``needs``."""
        return Theta(len(self), {f: self.theta_value(f) for f in needs})


def columns_for(needs) -> frozenset[str]:
    """The record columns theta fields ``needs`` read (``first_hit`` reads depth)."""
    return frozenset(THETA_COLUMN.get(f, "depth" if f == "first_hit" else f) for f in needs)


def hit_records(sc, v: Vertices, sel: np.ndarray, state, columns, flags=None, lifter=None) -> VertexRecords:
    """Records of the rows ``sel`` of BSDF hits ``v`` with the columns ``columns`` (a set of
    attribute names). ``state`` is the rows' :class:`~.batch.PathState` (occurrence counts and
    the tone state already include these vertices); ``flags`` : (n,) the path state before these
    vertices' own update (default ``state.flags``); ``lifter`` : the run's
    :class:`~nlnrc_style.tone.lift.Lifter` (needed for ``lifted_s``)."""
    m = v.mat[sel]
    r = VertexRecords(n=len(sel))
    if "p" in columns:
        r.p = v.p[sel]
    if "normal" in columns:
        r.normal = v.frame[sel, 2]
    if "wo" in columns:
        r.wo = -v.d[sel]
    if "roughness" in columns:
        r.roughness = sc.mat_roughness[m]
    if "albedo" in columns:
        r.albedo = sc.mat_albedo[m] if v.row is None or v.row is v.mat else v.mats.albedo[v.row[sel]]
    if "depth" in columns:
        r.depth = np.full(len(sel), v.depth)
    if "material" in columns:
        r.material = m
    if "shape" in columns:
        r.shape = v.shape[sel]
    flags = state.flags if flags is None else flags
    if "flags" in columns and flags is not None:
        r.flags = flags[sel].copy()
    if "pixel" in columns and state.pixel is not None:
        r.pixel = state.pixel[sel]
    if "occurrence" in columns and state.occ is not None:
        r.occurrence = state.occ[sel, m]
    if "uv" in columns:
        r.uv = interpolate_uv(sc, v.tri[sel], v.u[sel], v.v[sel], v.p[sel])
    if "emission" in columns:
        r.emission = v.le[sel]
    if "lifted_s" in columns:
        p, d = v.p[sel], v.d[sel]
        prev = p - v.t[sel, None] * d
        r.lifted_s, r.lift_method, r.lift_extrapolated = _need_lifter(lifter, state).lift(
            p, -d, prev, v.frame[sel, 2], state.tone[sel], state.pixel[sel], v.depth)
    return r


def _need_lifter(lifter, state):
    if lifter is None or state.tone is None or state.pixel is None:
        raise ValueError("theta field 'lifted_s' needs the run's anchor cache and the paths' tone state "
                         "(StyleEval.lifter, PathState.tone and pixel)")
    return lifter


def emitter_records(sc, depth: int, tri, y, sd, state, rows, columns, origin=None, lifter=None) -> VertexRecords:
    """Records of light-sampled points ``y`` (m, 3) on emitter triangles ``tri`` (m,), reached along
    unit directions ``sd`` (m, 3) from vertices ``origin`` (m, 3) whose path state is row ``rows``
    (m,) of ``state``: each point as a vertex of its own at ``depth`` (its normal is what a BSDF hit
    there would get, its occurrence counts itself, its prefix adds its shape; a light connection is
    not a delta event). ``origin`` and ``lifter`` are needed for ``lifted_s`` only."""
    shape = sc.tri_shape[tri].astype(np.int64)
    mat = sc.shape_material[shape]
    r = VertexRecords(n=len(tri))
    b1 = b2 = None
    if "normal" in columns or "uv" in columns:
        b1, b2 = barycentrics(sc.tri_p, tri, y)
    if "p" in columns:
        r.p = y
    if "normal" in columns:
        r.normal = K.shading_normals(tri, b1, b2, np.ascontiguousarray(sd), sc.geo)
    if "wo" in columns:
        r.wo = -sd
    if "depth" in columns:
        r.depth = np.full(len(tri), depth)
    if "material" in columns:
        r.material = mat
    if "shape" in columns:
        r.shape = shape
    if "flags" in columns and state.flags is not None:
        r.flags = state.flags[rows]
    if "pixel" in columns and state.pixel is not None:
        r.pixel = state.pixel[rows]
    if "occurrence" in columns and state.occ is not None:
        r.occurrence = state.occ[rows, mat] + 1
    if "uv" in columns:
        r.uv = interpolate_uv(sc, tri, b1, b2, y)
    if "lifted_s" in columns:
        lf = _need_lifter(lifter, state)
        tone = state.tone[rows].copy()
        lf.walk(tone, np.arange(len(tri)), shape, np.zeros(len(tri), bool))
        nrm = r.normal if r.normal is not None else K.shading_normals(tri, *barycentrics(sc.tri_p, tri, y),
                                                                       np.ascontiguousarray(sd), sc.geo)
        r.lifted_s, r.lift_method, r.lift_extrapolated = lf.lift(y, -sd, origin, nrm, tone, state.pixel[rows], depth)
    return r


def interpolate_uv(sc, tri, b1, b2, p) -> np.ndarray:
    """Texture coordinates (n, 2) of points p (n, 3) at barycentrics (b1, b2) of triangles ``tri``
    (the kernels' rule: kernels.texture_kernels.hit_uv)."""
    t = sc.mats.tex
    return TK.hit_uvs(np.ascontiguousarray(tri), np.ascontiguousarray(b1, np.float64),
                      np.ascontiguousarray(b2, np.float64), np.ascontiguousarray(p, np.float64), t.tri_uv, t.uv_kind,
                      t.to_object, t.tri_shape)


def barycentrics(tri_p: np.ndarray, tri: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(b1, b2) of points y (n, 3) on triangles ``tri`` (n,) (least squares in the plane)."""
    a = tri_p[tri, 0]
    e1, e2, r = tri_p[tri, 1] - a, tri_p[tri, 2] - a, y - a
    d11, d12, d22 = (e1 * e1).sum(1), (e1 * e2).sum(1), (e2 * e2).sum(1)
    r1, r2 = (r * e1).sum(1), (r * e2).sum(1)
    det = d11 * d22 - d12 * d12
    det = np.where(det != 0.0, det, 1.0)
    return (d22 * r1 - d12 * r2) / det, (d11 * r2 - d12 * r1) / det
