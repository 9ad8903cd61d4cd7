"""A batch of live paths as a structure of arrays, and the per-path blocks that travel with it.

:class:`PathBatch` is what every integrator's vertex step reads and writes (one row per live
path, all at one depth). :class:`BlockPool` holds per-path data that must follow a path through
compaction and child spawns (auxiliary frames of feature lines, for instance): a path carries a
reference ``ref`` to its newest node, and each node references its parent, so the children of a
path-tree vertex share their parent's prefix instead of copying it.
"""

from __future__ import annotations

import numpy as np

from ..kernels import path_kernels as K

NO_BLOCK = -1


class PathState:
    """Per-path state carried down a branch: path-state flags (n,) int64, material occurrence counts
    (n, n_materials) int32, camera image coordinate (n, 2) in pixels, tone state (n, 2) int64
    (prefix node and delta chain, :mod:`nlnrc_style.tone.lift`). Each field is None unless a
    style or binding needs it."""

    __slots__ = ("flags", "occ", "pixel", "tone")

    def __init__(self, flags=None, occ=None, pixel=None, tone=None):
        self.flags, self.occ, self.pixel, self.tone = flags, occ, pixel, tone

    def take(self, idx) -> "PathState":
        return PathState(*(None if a is None else a[idx] for a in (self.flags, self.occ, self.pixel, self.tone)))


class PathBatch:
    """n live paths at one depth.

    o, d : (n, 3) float64 ray ; o32, d32 : (n, 3) float32 copies for Embree ; tmax32 : (n,) float32
    or None ; key : (n,) uint64 random stream ; slot : (n,) row of the accumulator the path adds
    to ; root : (n,) tree root (film sample) ; ref : (n,) block reference (:class:`BlockPool`,
    -1 = none) ; beta : (n, 3) throughput ; eta : (n,) relative IOR product ; prev_pdf : (n,)
    solid-angle pdf of the last BSDF sample ; prev_delta : (n,) bool ; state : :class:`PathState` ;
    depth : int, segments traced so far. After a BSDF step, ``lobe`` (n,) int8 and ``event_eta``
    (n,) hold the event that made each ray (kernels.bsdf_kernels.LOBE_*), else None."""

    __slots__ = ("o", "d", "o32", "d32", "tmax32", "key", "slot", "root", "ref", "beta", "eta", "prev_pdf",
                 "prev_delta", "state", "depth", "lobe", "event_eta")

    def __init__(self, o, d, o32, d32, tmax32, key, slot, root, ref, beta, eta, prev_pdf, prev_delta, state, depth,
                 lobe=None, event_eta=None):
        self.o, self.d, self.o32, self.d32, self.tmax32 = o, d, o32, d32, tmax32
        self.key, self.slot, self.root, self.ref = key, slot, root, ref
        self.beta, self.eta, self.prev_pdf, self.prev_delta = beta, eta, prev_pdf, prev_delta
        self.state, self.depth = state, depth
        self.lobe, self.event_eta = lobe, event_eta

    def __len__(self) -> int:
        return len(self.key)

    @classmethod
    def start(cls, rays, state: PathState, root=None, ref=None, slot=None, depth: int = 0) -> "PathBatch":
        """Camera paths (throughput 1, emission seen directly with MIS weight 1) from ``rays`` =
        (o, d, o32, d32, tmax32, key) (:meth:`PathTracer.camera_rays`)."""
        o, d, o32, d32, t32, key = rays
        n = len(o)
        root = np.arange(n) if root is None else root
        return cls(o, d, o32, d32, t32, key, np.arange(n) if slot is None else slot, root,
                   np.full(n, NO_BLOCK, np.int64) if ref is None else ref, np.ones((n, 3)), np.ones(n), np.ones(n),
                   np.ones(n, bool), state, depth)

    def with_slot(self, slot: np.ndarray) -> "PathBatch":
        """The same paths adding to rows ``slot`` of another accumulator (arrays shared)."""
        return PathBatch(self.o, self.d, self.o32, self.d32, self.tmax32, self.key, slot, self.root, self.ref,
                         self.beta, self.eta, self.prev_pdf, self.prev_delta, self.state, self.depth, self.lobe,
                         self.event_eta)

    def continued(self, scattered, keep, slot=None, root=None, ref=None, state=None) -> "PathBatch":
        """The rows ``keep`` of the rays a BSDF step made (``scattered`` = the tuple of
        :func:`~nlnrc_style.kernels.path_kernels.scatter`), one depth further; slot, root, ref and
        state default to this batch's."""
        o, d, beta, eta, pdf, delta, _alive, lobe, ev_eta = scattered
        o, d, o32, d32, beta, eta, pdf, delta, slot, key = K.compact_paths(
            keep, o, d, beta, eta, pdf, delta, self.slot if slot is None else slot, self.key)
        root = (self.root if root is None else root)[keep]
        ref = (self.ref if ref is None else ref)[keep]
        state = (self.state if state is None else state).take(keep)
        return PathBatch(o, d, o32, d32, None, key, slot, root, ref, beta, eta, pdf, delta, state, self.depth + 1,
                         lobe[keep], ev_eta[keep])


class BlockPool:
    """Nodes of per-path data with parent links: ``data`` (n_nodes, width) float64, ``parent``
    (n_nodes,) int64 (-1 at a camera path's first node), ``depth`` (n_nodes,) int64.

    A path references its newest node; :meth:`extend` appends one node per path that references
    the path's previous one. Children spawned at a vertex reference the vertex's node (no copy),
    so N children of a vertex cost one node each per vertex they add, not a copy of the prefix."""

    def __init__(self, width: int, capacity: int = 1024):
        self.width = width
        self.data = np.zeros((capacity, width))
        self.parent = np.full(capacity, NO_BLOCK, np.int64)
        self.depth = np.zeros(capacity, np.int64)
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def extend(self, parent_refs: np.ndarray, data: np.ndarray, depth) -> np.ndarray:
        """Append one node per row (parent ``parent_refs`` (m,), data (m, width)); returns their refs."""
        refs = self.reserve(parent_refs, depth)
        self.data[self.size - len(refs):self.size] = data
        return refs

    def reserve(self, parent_refs: np.ndarray, depth) -> np.ndarray:
        """Append one node per row of ``parent_refs`` (m,), data left to the caller: the new nodes
        are the contiguous rows ``data[size - m:size]``. Returns their refs."""
        m = len(parent_refs)
        need = self.size + m
        if need > len(self.parent):
            cap = max(need, 2 * len(self.parent))
            self.data = np.concatenate([self.data, np.zeros((cap - len(self.data), self.width))])
            self.parent = np.concatenate([self.parent, np.full(cap - len(self.parent), NO_BLOCK, np.int64)])
            self.depth = np.concatenate([self.depth, np.zeros(cap - len(self.depth), np.int64)])
        refs = np.arange(self.size, need, dtype=np.int64)
        self.parent[refs] = parent_refs
        self.depth[refs] = depth
        self.size = need
        return refs

    def prefix(self, ref: int) -> list[int]:
        """The node chain of reference ``ref``, newest first."""
        out = []
        while ref != NO_BLOCK:
            out.append(int(ref))
            ref = self.parent[ref]
        return out


class Blocks:
    """The per-path blocks of one integrator: a spec (see :class:`BlockSpec`) and its pool.

    The integrators call :meth:`start` for camera paths, :meth:`at_vertices` where a route
    stores vertices (the general route, training, the cached chain and gathers; the fused routes
    carry references through without adding nodes) and :meth:`observe` wherever live paths are
    visible between stages, on every route."""

    def __init__(self, spec):
        self.spec = spec
        self.pool = BlockPool(spec.width)

    def start(self, batch: PathBatch, camera=None, fresh: bool = True) -> None:
        """First nodes of a wavefront's camera paths; with ``fresh`` the pool starts empty (it
        holds one wavefront; the plain tracer's parts share it and pass False). ``camera(rows,
        offset)`` makes camera rays of the paths ``rows`` with an image offset
        (:meth:`BlockSpec.set_camera`)."""
        if fresh:
            self.pool.size = 0
        self.spec.set_camera(camera)
        refs = self.pool.reserve(np.full(len(batch), NO_BLOCK, np.int64), batch.depth)
        self.spec.write_initial(batch, self.pool.data[self.pool.size - len(refs):self.pool.size])
        batch.ref = refs

    def at_vertices(self, batch: PathBatch, rows: np.ndarray, vertices) -> None:
        """Append a node for the rows of ``batch`` that reached stored ``vertices``: the hit rows
        ``rows``, or the rows the spec asks for (:meth:`BlockSpec.rows`)."""
        rows = self.spec.rows(batch, rows)
        if len(rows):
            parents = batch.ref[rows]
            refs = self.pool.reserve(parents, batch.depth)
            self.spec.write_vertex(batch, rows, vertices, parents,
                                   self.pool.data[self.pool.size - len(refs):self.pool.size])
            batch.ref[rows] = refs

    def observe(self, route: str, ref: np.ndarray, root: np.ndarray, depth: int) -> None:
        self.spec.observe(self.pool, route, ref, root, depth)


class BlockSpec:
    """What a per-path block stores (override the three methods): ``width`` floats per node."""

    width: int = 1

    def rows(self, batch: PathBatch, hit_rows: np.ndarray) -> np.ndarray:
        """The rows of ``batch`` that get a node at this vertex (default: the hits ``hit_rows``)."""
        return hit_rows

    def set_camera(self, camera) -> None:
        """``camera(rows (m,), offset (m, 2) pixels) -> (o, d, o32, d32, tmax32, key)``: camera rays
        of the wavefront's camera samples ``rows``, moved by an image offset with their own lens
        sample (None when the integrator has none to give)."""

    def initial(self, batch: PathBatch) -> np.ndarray:
        """(n, width) first node of each camera path."""
        return np.zeros((len(batch), self.width))

    def write_initial(self, batch: PathBatch, out: np.ndarray) -> None:
        """Write the first nodes into ``out`` (n, width), a view of the pool (default:
        :meth:`initial`'s)."""
        out[:] = self.initial(batch)

    def write_vertex(self, batch: PathBatch, rows: np.ndarray, vertices, parents: np.ndarray,
                     out: np.ndarray) -> None:
        """Write the nodes of ``rows`` into ``out`` (len(rows), width), a view of the pool; their
        parents are the nodes ``parents`` (default: :meth:`at_vertex`'s)."""
        out[:] = self.at_vertex(batch, rows, vertices)

    def at_vertex(self, batch: PathBatch, rows: np.ndarray, vertices) -> np.ndarray:
        """(len(rows), width) node of the vertex each of ``rows`` reached."""
        return np.zeros((len(rows), self.width))

    def observe(self, pool: BlockPool, route: str, ref: np.ndarray, root: np.ndarray, depth: int) -> None:
        """Called with the live paths' references and roots between stages of every route."""
