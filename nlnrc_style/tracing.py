"""Ray tracing. This is the only module that calls embreex.

:class:`EmbreeTracer` uploads one Embree ``TriangleMesh`` per shape (``geomID`` = shape index) and
traces float32 rays in 64k chunks over a 2-thread pool (embreex releases the GIL);
``intersect_raw`` (Embree's own hit arrays, :class:`RawHits`) and ``occluded(serial=True)`` trace
in the calling thread, for callers that run their own worker threads.
:class:`NumpyTracer` is a slow, exact pure-numpy intersector (Moeller-Trumbore) for parity
tests. Both return global triangle indices, barycentrics ``(u, v)`` and parametric ``t``.

Ray offsets are scale-aware (:func:`offset_scale`): no literal epsilons in shading code.
"""

from __future__ import annotations

import os
import threading
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass

import numba as nb
import numpy as np

from .kernels import JIT, serial_kernels
from .kernels.bundles import RawHits  # noqa: F401  (Embree's hits, re-exported)

CHUNK = 65536
# Origins are offset along the geometric normal by OFFSET_REL times the magnitude of the
# position (float32 has 24 bits, so 2^-24 is its relative rounding; Embree's own test adds a few
# ulps). PLATFORM.md measured 0 % self-hits from ~1e-6 relative; this keeps a 20x margin.
OFFSET_REL = 2.0e-5


@dataclass(frozen=True)
class HitBatch:
    """Closest hits of n rays.

    tri : (n,) int64 global triangle index, -1 for a miss ; u, v : (n,) barycentrics of
    vertices 1 and 2 ; t : (n,) distance along the (unit) direction, inf for a miss.
    """

    tri: np.ndarray
    u: np.ndarray
    v: np.ndarray
    t: np.ndarray

    def __len__(self) -> int:
        return len(self.tri)


def offset_scale(p: np.ndarray, extent: float) -> np.ndarray:
    """Scale-aware offset distance for points p (n, 3): OFFSET_REL x (|p|_inf + extent / 64)."""
    return OFFSET_REL * (np.max(np.abs(p), axis=1) + extent / 64.0)


def spawn_origin(p: np.ndarray, ng: np.ndarray, d: np.ndarray, extent: float) -> np.ndarray:
    """Offset p along the geometric normal ng, to the side that direction d leaves through."""
    side = np.where(np.einsum("ij,ij->i", d, ng) >= 0.0, 1.0, -1.0)
    return p + (side * offset_scale(p, extent))[:, None] * ng


class EmbreeTracer:
    """Embree 4 via embreex; one geometry per shape.

    Parameters
    ----------
    scene : Scene
    threads : int, default ``min(2, os.cpu_count())``
    """

    def __init__(self, scene, threads: int | None = None):
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh

        self.threads = threads or min(2, os.cpu_count() or 1)
        self._scene = rtcs.EmbreeScene()
        self._meshes = []
        offsets = []
        for s in scene.shapes:
            tris = scene.tri_p[s.tri_start:s.tri_start + s.tri_count].astype(np.float32)
            self._meshes.append(TriangleMesh(self._scene, np.ascontiguousarray(tris)))
            offsets.append(s.tri_start)
        self.tri_offset = np.array(offsets, dtype=np.int64)
        # One numba thread in each worker: the anchor prepass runs its compiled chunk stages there.
        self._pool = ThreadPoolExecutor(self.threads, initializer=serial_kernels) if self.threads > 1 else None
        # Commit the BVH once before sharing the scene between threads.
        self._scene.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))
        self.rays_traced = 0
        self._count_lock = threading.Lock()

    def _map(self, fn, n, serial=False):
        if serial:
            return [fn(a, min(a + CHUNK, n)) for a in range(0, n, CHUNK)]
        chunks = self._chunks(n, CHUNK)
        if self._pool is None or len(chunks) == 1:
            return [fn(a, b) for a, b in chunks]
        return list(self._pool.map(lambda ab: fn(*ab), chunks))

    def _chunks(self, n, chunk):
        """Row ranges [(a, b)] of ``n`` rays: even, at least one per thread and a multiple of the
        threads in number, at most ``chunk`` rays each (smaller chunks let the pool balance
        batches whose rays cost unevenly)."""
        k = max(self.threads, -(-n // chunk))
        k = -(-k // self.threads) * self.threads
        step = max(1, -(-n // k))
        return [(a, min(a + step, n)) for a in range(0, n, step)]

    def _count(self, n):
        with self._count_lock:
            self.rays_traced += n

    def intersect(self, o: np.ndarray, d: np.ndarray, tmax: np.ndarray | None = None) -> HitBatch:
        """Closest hit of rays with unit directions; o, d : (n, 3) ; tmax : (n,) or None.

        float32 C-contiguous inputs are used as they are (no copy); ``tmax`` is not modified."""
        n = len(o)
        o32 = np.ascontiguousarray(o, dtype=np.float32)
        d32 = np.ascontiguousarray(d, dtype=np.float32)
        far = np.full(n, np.inf, np.float32) if tmax is None else np.array(tmax, dtype=np.float32)
        tri = np.empty(n, np.int64)
        u = np.empty(n, np.float64)
        v = np.empty(n, np.float64)
        t = np.empty(n, np.float64)

        def run(a, b):
            r = self._scene.run(o32[a:b], d32[a:b], dists=far[a:b], output=1)
            _map_hits(r["geomID"], r["primID"], r["u"], r["v"], r["tfar"], self.tri_offset,
                      tri[a:b], u[a:b], v[a:b], t[a:b])

        self._map(run, n)
        self._count(n)
        return HitBatch(tri, u, v, t)

    def closest_chunks(self, o32: np.ndarray, d32: np.ndarray, tmax: np.ndarray | None, fn, chunk: int = CHUNK) -> list:
        """Closest hits of float32 C-contiguous rays o32, d32 (n, 3) (tmax (n,) float32 or None, not
        modified) in chunks of at most ``chunk`` rays on the pool, each chunk handed to
        ``fn(k, a, b, geom, prim, u, v)`` in the thread that traced it: chunk k of rows a .. b,
        Embree's per-geometry ids (geom -1: a miss; the triangle is ``tri_offset[geom] + prim``)
        and float32 barycentrics. Chunks start in order. Returns fn's results in chunk order."""
        n = len(o32)
        far = np.full(n, np.inf, np.float32) if tmax is None else np.array(tmax, dtype=np.float32)
        cuts = list(enumerate(self._chunks(n, chunk)))

        def run(k_ab):
            k, (a, b) = k_ab
            r = self._scene.run(o32[a:b], d32[a:b], dists=far[a:b], output=1)
            return fn(k, a, b, r["geomID"], r["primID"], r["u"], r["v"])

        out = list(map(run, cuts)) if self._pool is None or len(cuts) == 1 else list(self._pool.map(run, cuts))
        self._count(n)
        return out

    def intersect_raw(self, o32: np.ndarray, d32: np.ndarray, tmax: np.ndarray | None = None) -> RawHits:
        """Closest hits as Embree reports them, in the calling thread: float32 C-contiguous o32,
        d32 (n, 3), tmax (n,) float32 or None (not modified)."""
        n = len(o32)
        far = np.full(n, np.inf, np.float32) if tmax is None else np.array(tmax, dtype=np.float32)
        parts = self._map(lambda a, b: self._scene.run(o32[a:b], d32[a:b], dists=far[a:b], output=1), n,
                          serial=True)
        self._count(n)
        if len(parts) == 1:
            r = parts[0]
            return RawHits(r["geomID"], r["primID"], r["u"], r["v"], r["tfar"])
        return RawHits(*(np.concatenate([r[k] for r in parts]) for k in ("geomID", "primID", "u", "v", "tfar")))

    def occluded(self, o: np.ndarray, d: np.ndarray, tmax: np.ndarray, scratch_tmax: bool = False,
                 serial: bool = False) -> np.ndarray:
        """True where something blocks the segment o + t d, 0 < t < tmax. (n,) bool

        Embree overwrites its tmax buffer: ``tmax`` is copied unless ``scratch_tmax`` says the
        caller does not need it any more (a float32 array it owns). ``serial`` traces in the calling
        thread instead of the pool."""
        n = len(o)
        o32 = np.ascontiguousarray(o, dtype=np.float32)
        d32 = np.ascontiguousarray(d, dtype=np.float32)
        reuse = scratch_tmax and tmax.dtype == np.float32 and tmax.flags.c_contiguous
        far = tmax if reuse else np.array(tmax, dtype=np.float32)
        out = np.empty(n, bool)

        def run(a, b):
            r = self._scene.run(o32[a:b], d32[a:b], dists=far[a:b], query="OCCLUDED")
            out[a:b] = r != -1

        self._map(run, n, serial)
        self._count(n)
        return out


@nb.njit(**JIT)
def _map_hits(geom, prim, u_in, v_in, tfar, tri_offset, tri, u, v, t):
    """Embree's per-geometry ids -> global triangle index; misses get -1 and t = inf."""
    for i in range(geom.shape[0]):
        g = geom[i]
        if g >= 0:
            tri[i] = tri_offset[g] + prim[i]
            u[i] = u_in[i]
            v[i] = v_in[i]
            t[i] = tfar[i]
        else:
            tri[i] = -1
            u[i] = 0.0
            v[i] = 0.0
            t[i] = np.inf


class NumpyTracer:
    """Exact Moeller-Trumbore intersection against every triangle (float64). For tests only."""

    def __init__(self, scene, block: int = 4096):
        self.p = scene.tri_p
        self.block = block
        self.rays_traced = 0
        self.tri_offset = np.array([s.tri_start for s in scene.shapes], dtype=np.int64)
        self._tri_shape = np.asarray(scene.tri_shape, dtype=np.int64)

    def intersect_raw(self, o32, d32, tmax=None) -> RawHits:
        """:meth:`EmbreeTracer.intersect_raw` from the exact intersector (float32 outputs)."""
        h = self.intersect(np.asarray(o32, np.float64), np.asarray(d32, np.float64), tmax)
        hit = h.tri >= 0
        geom = np.where(hit, self._tri_shape[np.maximum(h.tri, 0)], -1).astype(np.int32)
        prim = np.where(hit, h.tri - self.tri_offset[np.maximum(geom, 0)], -1).astype(np.int32)
        far = np.full(len(h), np.inf) if tmax is None else np.asarray(tmax, np.float64)
        return RawHits(geom, prim, h.u.astype(np.float32), h.v.astype(np.float32),
                       np.where(hit, h.t, far).astype(np.float32))

    def closest_chunks(self, o32, d32, tmax, fn, chunk: int = CHUNK) -> list:
        """:meth:`EmbreeTracer.closest_chunks` in the calling thread, from the exact intersector."""
        cuts = [(a, min(a + chunk, len(o32))) for a in range(0, len(o32), chunk)]
        out = []
        for k, (a, b) in enumerate(cuts):
            h = self.intersect_raw(o32[a:b], d32[a:b], None if tmax is None else tmax[a:b])
            out.append(fn(k, a, b, h.geom, h.prim, h.u, h.v))
        return out

    def intersect(self, o, d, tmax=None) -> HitBatch:
        n = len(o)
        best_t = np.full(n, np.inf) if tmax is None else np.asarray(tmax, np.float64).copy()
        best = np.full(n, -1, np.int64)
        bu = np.zeros(n)
        bv = np.zeros(n)
        for a in range(0, len(self.p), self.block):
            p = self.p[a:a + self.block]
            e1 = p[:, 1] - p[:, 0]
            e2 = p[:, 2] - p[:, 0]
            pv = np.cross(d[:, None, :], e2[None])
            det = np.einsum("rtk,tk->rt", pv, e1)
            ok = np.abs(det) > 1e-300
            inv = 1.0 / np.where(ok, det, 1.0)
            tv = o[:, None, :] - p[None, :, 0]
            u = np.einsum("rtk,rtk->rt", tv, pv) * inv
            qv = np.cross(tv, e1[None])
            v = np.einsum("rk,rtk->rt", d, qv) * inv
            t = np.einsum("rtk,tk->rt", qv, e2) * inv
            ok &= (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0)
            t = np.where(ok, t, np.inf)
            j = np.argmin(t, axis=1)
            tj = t[np.arange(n), j]
            better = tj < best_t
            best_t = np.where(better, tj, best_t)
            best = np.where(better, a + j, best)
            bu = np.where(better, u[np.arange(n), j], bu)
            bv = np.where(better, v[np.arange(n), j], bv)
        best_t = np.where(best >= 0, best_t, np.inf)
        self.rays_traced += n
        return HitBatch(best, bu, bv, best_t)

    def occluded(self, o, d, tmax, scratch_tmax: bool = False, serial: bool = False):
        h = self.intersect(o, d, tmax)
        return h.tri >= 0
