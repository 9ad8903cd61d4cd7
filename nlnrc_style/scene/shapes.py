"""Shape plugins -> triangle meshes in world space.

Each builder returns a :class:`TriMesh` (float64 world vertices, int faces, optional vertex
normals). ``sphere`` is tessellated for Embree but keeps its analytic centre and radius so hits
are shaded with the exact normal (the hit point stays on the traced triangle: see
``kernels.path_kernels.surface``).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from .transforms import transform_normals, transform_points

MESH_FILE_TYPES = ("obj", "ply", "stl", "gltf", "glb", "off")
TEXT_MESH_TYPES = ("obj", "off")
SPHERE_SUBDIVISIONS = 5  # icosphere level: 20480 triangles, max normal deviation ~0.6 degrees


@dataclass
class TriMesh:
    """Triangle mesh in world space.

    V : (nv, 3) float64 ; F : (nf, 3) int64 ; N : (nv, 3) float64 unit vertex normals or None (flat)
    sphere : (center (3,), radius) for analytic spheres, else None.
    """

    V: np.ndarray
    F: np.ndarray
    N: np.ndarray | None = None
    sphere: tuple[np.ndarray, float] | None = None
    UV: np.ndarray | None = None  # (nv, 2) texture coordinates
    #: (nf, 3) per-face tangent dp/du (not unit), which orients anisotropic BSDFs; None = derive
    #: it as Mitsuba 3 does (:func:`face_tangents`).
    T: np.ndarray | None = None


def face_tangents(V: np.ndarray, F: np.ndarray, UV: np.ndarray | None) -> np.ndarray:
    """dp/du of every face (nf, 3), Mitsuba 3's rule for meshes: from the texture coordinates
    when the face's uv map is not degenerate, else the first edge p1 - p0 (its default uv is the
    barycentric (b1, b2))."""
    p = V[F]
    dp0, dp1 = p[:, 1] - p[:, 0], p[:, 2] - p[:, 0]
    T = dp0.copy()
    if UV is not None:
        uv = UV[F]
        d0, d1 = uv[:, 1] - uv[:, 0], uv[:, 2] - uv[:, 0]
        det = d0[:, 0] * d1[:, 1] - d0[:, 1] * d1[:, 0]
        ok = det != 0.0
        T[ok] = (d1[ok, 1, None] * dp0[ok] - d0[ok, 1, None] * dp1[ok]) / det[ok, None]
    return T


def rectangle() -> TriMesh:
    """[-1, 1]^2 in the local z = 0 plane, normal +z."""
    V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=np.float64)
    return TriMesh(V, np.array([[0, 1, 2], [0, 2, 3]]), UV=(V[:, :2] + 1.0) / 2.0)


def _cube_uv() -> dict:
    """{(axis, sign): {corner: uv}} of Mitsuba 3's cube (its 24 vertices and texture coordinates,
    read off ``mi.traverse`` of a ``cube``)."""
    rows = [  # normal axis, sign, then 4 x (corner, uv)
        (1, -1, [((1, -1, -1), (0, 1)), ((1, -1, 1), (1, 1)), ((-1, -1, 1), (1, 0)), ((-1, -1, -1), (0, 0))]),
        (1, 1, [((1, 1, -1), (0, 1)), ((-1, 1, -1), (1, 1)), ((-1, 1, 1), (1, 0)), ((1, 1, 1), (0, 0))]),
        (0, 1, [((1, -1, -1), (0, 1)), ((1, 1, -1), (1, 1)), ((1, 1, 1), (1, 0)), ((1, -1, 1), (0, 0))]),
        (2, 1, [((1, -1, 1), (0, 1)), ((1, 1, 1), (1, 1)), ((-1, 1, 1), (1, 0)), ((-1, -1, 1), (0, 0))]),
        (0, -1, [((-1, -1, 1), (0, 1)), ((-1, 1, 1), (1, 1)), ((-1, 1, -1), (1, 0)), ((-1, -1, -1), (0, 0))]),
        (2, -1, [((1, 1, -1), (0, 1)), ((1, -1, -1), (1, 1)), ((-1, -1, -1), (1, 0)), ((-1, 1, -1), (0, 0))]),
    ]
    return {(a, s): dict(corners) for a, s, corners in rows}


_CUBE_UV = _cube_uv()


def cube() -> TriMesh:
    """[-1, 1]^3, outward normals, flat faces (4 vertices per face)."""
    Vs, Fs = [], []
    for axis in range(3):
        for sign in (-1.0, 1.0):
            u, v = [(1, 2), (2, 0), (0, 1)][axis]
            quad = []
            for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1)):
                p = np.zeros(3)
                p[axis], p[u], p[v] = sign, a, b
                quad.append(p)
            base = len(Vs) * 4
            Vs.append(np.array(quad))
            # (u, v, axis) is right-handed, so the CCW quad faces +axis; flip it for -axis.
            Fs.append([[base, base + 1, base + 2], [base, base + 2, base + 3]] if sign > 0 else
                      [[base, base + 2, base + 1], [base, base + 3, base + 2]])
    V = np.concatenate(Vs)
    # Texture coordinates of Mitsuba 3's cube: each face's corners as its mesh lists them.
    uv = np.array([_CUBE_UV[(axis, sign)][tuple(int(c) for c in p)] for axis in range(3) for sign in (-1, 1)
                   for p in V[len(V) // 6 * (2 * axis + (sign > 0)):][:4]], dtype=np.float64)
    # dp/du of Mitsuba 3's cube faces (read off its surface interactions), in face order
    # -x, +x, -y, +y, -z, +z, two triangles each.
    T = np.repeat(np.array([[0, 1, 0], [0, 1, 0], [0, 0, 1], [-1, 0, 0], [0, -1, 0], [0, 1, 0]], float), 2, axis=0)
    return TriMesh(V, np.array(Fs).reshape(-1, 3), UV=uv, T=T)


def disk(segments: int = 128) -> TriMesh:
    """Unit disk in the local z = 0 plane, normal +z (a triangle fan)."""
    phi = 2.0 * np.pi * np.arange(segments) / segments
    V = np.concatenate([[[0.0, 0.0, 0.0]], np.stack([np.cos(phi), np.sin(phi), np.zeros(segments)], -1)])
    i = np.arange(segments)
    F = np.stack([np.zeros(segments, int), 1 + i, 1 + (i + 1) % segments], -1)
    return TriMesh(V, F, UV=(V[:, :2] + 1.0) / 2.0)


def icosphere(level: int = SPHERE_SUBDIVISIONS) -> tuple[np.ndarray, np.ndarray]:
    """Unit icosphere (vertices on the sphere) with outward winding."""
    t = (1.0 + 5.0**0.5) / 2.0
    V = np.array([[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t],
                  [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]], dtype=np.float64)
    F = np.array([[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
                  [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
                  [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]])
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    for _ in range(level):
        edges = np.sort(np.concatenate([F[:, [0, 1]], F[:, [1, 2]], F[:, [2, 0]]]), axis=1)
        uniq, inv = np.unique(edges, axis=0, return_inverse=True)
        mid = V[uniq[:, 0]] + V[uniq[:, 1]]
        mid /= np.linalg.norm(mid, axis=1, keepdims=True)
        m = len(V) + inv.reshape(3, -1).T  # midpoints of edges (01, 12, 20)
        V = np.concatenate([V, mid])
        a, b, c = F[:, 0], F[:, 1], F[:, 2]
        F = np.concatenate([np.stack([a, m[:, 0], m[:, 2]], -1), np.stack([b, m[:, 1], m[:, 0]], -1),
                            np.stack([c, m[:, 2], m[:, 1]], -1), np.stack([m[:, 0], m[:, 1], m[:, 2]], -1)])
    return V, F


def load_mesh_file(path: str, key: str) -> TriMesh:
    """Load a mesh file with trimesh (all formats it reads; scenes are flattened into one mesh)."""
    import trimesh

    if not os.path.isfile(path):
        raise ConfigError(f"mesh file not found: {path}", key)
    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext in TEXT_MESH_TYPES:
        # trimesh guesses the encoding of non-UTF-8 text with an optional module and fails with
        # "No module named 'charset_normalizer'": say what is wrong with the file instead.
        with open(path, "rb") as f:
            raw = f.read()
        try:
            raw.decode("utf-8")
        except UnicodeDecodeError as e:
            raise ConfigError(f"cannot read mesh file {path}: not a text {ext.upper()} file (byte {e.start} is not "
                              "UTF-8)", key) from None
    try:
        mesh = trimesh.load(path, force="mesh", process=False)
    except Exception as e:  # trimesh raises many types on malformed files
        raise ConfigError(f"cannot read mesh file {path}: malformed {ext.upper()} ({type(e).__name__}: {e})",
                          key) from None
    if not isinstance(mesh, trimesh.Trimesh) or len(mesh.faces) == 0:
        raise ConfigError(f"mesh file {path} has no triangles", key)
    V = np.asarray(mesh.vertices, dtype=np.float64)
    F = np.asarray(mesh.faces, dtype=np.int64)
    uv = getattr(mesh.visual, "uv", None)
    uv = np.array(uv, dtype=np.float64) if uv is not None and len(uv) == len(V) else None
    if uv is not None and ext == "obj":
        uv[:, 1] = 1.0 - uv[:, 1]  # Mitsuba's OBJ reader flips v (image rows run down from v = 0)
    N = _file_normals(path, V, F)
    return TriMesh(V, F, N if N is not None else vertex_normals(V, F), UV=uv)


def vertex_normals(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """Smooth unit vertex normals (nv, 3): face normals summed with the weight of the angle at
    each corner (Thuermer and Wuethrich 1998), the rule Mitsuba 3 applies to a mesh file without
    normals unless ``face_normals`` is set. A vertex of only degenerate faces gets 0 (the loader
    then shades its triangles flat)."""
    p = V[F]  # (nf, 3 corners, 3)
    fn = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    ln = np.linalg.norm(fn, axis=1, keepdims=True)
    fn = np.where(ln > 0, fn / np.where(ln > 0, ln, 1.0), 0.0)
    N = np.zeros_like(V)
    for c in range(3):
        e1 = p[:, (c + 1) % 3] - p[:, c]
        e2 = p[:, (c + 2) % 3] - p[:, c]
        l1 = np.linalg.norm(e1, axis=1)
        l2 = np.linalg.norm(e2, axis=1)
        ok = (l1 > 0) & (l2 > 0)
        cosang = np.einsum("ij,ij->i", e1, e2) / np.where(ok, l1 * l2, 1.0)
        ang = np.where(ok, np.arccos(np.clip(cosang, -1.0, 1.0)), 0.0)
        np.add.at(N, F[:, c], fn * ang[:, None])
    ln = np.linalg.norm(N, axis=1, keepdims=True)
    return np.where(ln > 0, N / np.where(ln > 0, ln, 1.0), 0.0)


def _file_normals(path: str, V: np.ndarray, F: np.ndarray) -> np.ndarray | None:
    """Vertex normals stored in an OBJ / PLY file (None if absent), matching ``V`` row for row.

    ``trimesh.load`` does not say whether normals came from the file or were computed, so the
    raw loader is asked; without file normals the mesh is shaded flat, as Mitsuba does."""
    from trimesh.exchange.load import mesh_loaders

    ext = os.path.splitext(path)[1].lower().lstrip(".")
    if ext not in ("obj", "ply"):
        return None
    try:
        with open(path, "rb") as f:
            raw = mesh_loaders[ext](f, file_type=ext)
    except Exception:
        return None
    geoms = list(raw["geometry"].values()) if "geometry" in raw else [raw]
    if len(geoms) != 1:
        return None
    g = geoms[0]
    n = g.get("vertex_normals")
    if n is None or len(n) != len(V) or not np.array_equal(np.asarray(g["faces"]), F):
        return None
    n = np.asarray(n, dtype=np.float64)
    ln = np.linalg.norm(n, axis=1, keepdims=True)
    return np.where(ln > 0, n / np.where(ln > 0, ln, 1.0), 0.0)


def to_world(mesh: TriMesh, m: np.ndarray, key: str) -> TriMesh:
    """Transform a local mesh by 4x4 ``m``; a mirroring transform keeps outward winding."""
    V = transform_points(m, mesh.V)
    F = mesh.F
    det = np.linalg.det(m[:3, :3])
    if not np.isfinite(det) or abs(det) < 1e-300:
        raise ConfigError("to_world is singular (degenerate geometry)", key)
    T = mesh.T if mesh.T is not None else face_tangents(mesh.V, F, mesh.UV)  # before any reordering
    T = T @ m[:3, :3].T
    if det < 0:
        F = F[:, ::-1].copy()
    N = transform_normals(m, mesh.N) if mesh.N is not None else None
    return TriMesh(V, F, N, UV=mesh.UV, T=T)


def flip(mesh: TriMesh) -> TriMesh:
    """Reverse the orientation (``flip_normals``)."""
    T = mesh.T if mesh.T is not None else face_tangents(mesh.V, mesh.F, mesh.UV)
    return TriMesh(mesh.V, mesh.F[:, ::-1].copy(), -mesh.N if mesh.N is not None else None, mesh.sphere, mesh.UV, T)


def clean(mesh: TriMesh, key: str) -> tuple[TriMesh, int]:
    """Reject NaN/Inf vertices and out-of-range faces; drop zero-area triangles.

    Returns the cleaned mesh and the number of triangles dropped. Fails when nothing is left."""
    if not np.all(np.isfinite(mesh.V)):
        raise ConfigError("mesh has NaN or Inf vertex coordinates", key)
    if mesh.F.size and (mesh.F.min() < 0 or mesh.F.max() >= len(mesh.V)):
        raise ConfigError("mesh has face indices out of range", key)
    p = mesh.V[mesh.F]
    cr = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    area2 = np.linalg.norm(cr, axis=1)
    scale = np.max(np.abs(mesh.V)) if len(mesh.V) else 1.0
    keep = area2 > (scale * 1e-12) ** 2
    if not np.any(keep):
        raise ConfigError("degenerate geometry: every triangle has zero area", key)
    T = mesh.T[keep] if mesh.T is not None else None
    return TriMesh(mesh.V, mesh.F[keep], mesh.N, mesh.sphere, mesh.UV, T), int(np.sum(~keep))
