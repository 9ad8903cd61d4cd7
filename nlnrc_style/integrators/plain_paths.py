"""The fused route: paths with no styled vertex ahead, traced like the base tracer's.

A vertex of such a path runs the stages of :mod:`.engine` fused in one compiled kernel
(``kernels.path_kernels.shade``), over parts of the wavefront that the worker threads trace to
their end, compacting the part's own arrays in place. The path tree sends here the sub-paths that
cannot be styled (and the first step of such children, ``child_bounce``); the base tracer sends
every camera path.
"""

from __future__ import annotations

import threading

import numpy as np

from ..kernels import path_kernels as K
from ..kernels.bundles import Aovs, PathArrays, RawHits, aovs, path_arrays, shadow_rays
from .stats import RenderStats, Timer

_NO_COUNTS = np.zeros(1)


class PlainPaths:
    """The fused route of integrator ``owner`` (its scene, tracer, workers and stats; its
    ``blocks`` (or None) observe the live paths after every vertex)."""

    def __init__(self, owner):
        self.owner = owner
        self.lock = threading.Lock()

    def trace(self, batch, L: np.ndarray, aov: Aovs | None = None, counts: np.ndarray | None = None) -> None:
        """Trace the paths of ``batch`` (:class:`~.batch.PathBatch`, not modified) to their end,
        adding their radiance to ``L[batch.slot]``; first-hit AOVs to ``aov`` (default: none),
        vertices counted into ``counts[batch.root]`` (default: not counted).

        The paths are cut into parts of at most ``PART`` rows; each part is traced to its end by one
        worker thread (serial kernels, serial tracer calls), so the live state of a part stays in
        cache. Paths are independent and write distinct rows of ``L``, so the result does not
        depend on the cut or on the number of workers."""
        cols = (batch.d, batch.o32, batch.d32, batch.beta, batch.eta, batch.prev_pdf, batch.prev_delta, batch.key,
                batch.slot, batch.root, batch.ref)
        sinks = aovs(1) if aov is None else aov
        depth, tmax32 = batch.depth, batch.tmax32
        # Vertices per row of L (rows are distinct between paths, so parts do not race).
        row_nodes = np.zeros(len(L)) if counts is not None else None

        def part(ab):
            a, b = ab
            paths = PathArrays(*(np.array(x[a:b]) for x in cols))
            return self.trace_part(paths, b - a, None if tmax32 is None else tmax32[a:b], L, sinks, depth, row_nodes,
                                   write_aov=aov is not None)

        self.owner.workers.run(len(batch), part, self.owner.stats)
        if counts is not None:
            counts += np.bincount(batch.root, weights=row_nodes[batch.slot], minlength=len(counts))

    def trace_part(self, paths: PathArrays, m: int, tmax32, L, aov: Aovs, depth: int, row_nodes=None, st=None,
                   write_aov: bool = True):
        """Trace rows [0, m) of ``paths`` (the part's own arrays, compacted in place) to their end.
        AOVs are written at the camera vertex (depth 0, with ``write_aov``); ``row_nodes`` (rows of
        L) counts the vertices each row's path reaches (None: not counted). ``st`` collects the
        part's stats. Returns (timings (seconds per stage), ray counts, vertices) of the part."""
        owner = self.owner
        sc = owner.scene
        integ = sc.integrator
        tracer = owner.tracer
        blocks = getattr(owner, "blocks", None)
        max_depth = integ.depth_bound
        st = RenderStats() if st is None else st
        shadow = shadow_rays(m)
        env = sc.env.radiance if sc.env is not None else np.zeros(3)
        cam = sc.camera
        mats = sc.mats.with_scratch()  # this part's own row for textured hits
        while m and depth < max_depth:
            with Timer(st, "intersect"):
                hits = tracer.intersect_raw(paths.o32[:m], paths.d32[:m], tmax32)
                st.rays["camera" if depth == 0 else "bounce"] += m

            # One fused stage per vertex: interaction, emission (MIS-weighted), light sampling and
            # BSDF sampling with Russian roulette (kernels.path_kernels.shade).
            with Timer(st, "shade"):
                m_next, n_shadow, n_hit = K.shade(
                    RawHits(hits.geom, hits.prim, hits.u, hits.v, hits.t), tracer.tri_offset, paths, L, depth,
                    not (integ.hide_emitters and depth == 0), depth + 1 < max_depth, depth + 1 >= integ.rr_depth,
                    sc.geo, sc.lights, mats, env, sc.env is not None, sc.extent, write_aov and depth == 0, aov,
                    cam.origin, cam.forward, shadow, row_nodes is not None,
                    _NO_COUNTS if row_nodes is None else row_nodes)
            st.vertices += n_hit
            if depth + 1 >= max_depth:
                break
            # Shadow rays of the light samples.
            if sc.emitters and n_shadow:
                with Timer(st, "shadow"):
                    occ = tracer.occluded(shadow.so32[:n_shadow], shadow.sd32[:n_shadow], shadow.st32[:n_shadow],
                                          scratch_tmax=True, serial=True)
                    st.rays["shadow"] += n_shadow
                    K.add_unoccluded(L, shadow.s_idx, occ, shadow.contrib)
            m = m_next
            tmax32 = None
            depth += 1
            if blocks is not None and m:
                with self.lock:
                    blocks.observe("plain", paths.ref[:m], paths.root[:m], depth)
        return st.timings, st.rays, st.vertices

    def children(self, v, vkeys, vrows, child, salt, roots, refs, counts, wait: bool = True):
        """Estimates X (n, 3) of n children that are plain paths: child i starts at vertex
        ``vrows[i]`` of the wavefront's vertices ``v`` (:class:`~.vertex.Vertices`, keys ``vkeys``)
        with child index ``child[i]``, key salt ``salt``, tree root ``roots[i]`` and block
        reference ``refs[i]`` (its parent vertex's). Plain paths need no path state.

        Like the base tracer, the children are cut into parts that the worker threads trace to
        their end: first step (``child_bounce``), shadow rays, then :meth:`trace_part`. Same result
        as :meth:`~.engine.VertexStep.branch` and the general route, which the children of styled
        sub-paths take. With ``wait`` False the parts are only submitted: returns (x, done) and
        x is complete after ``done()``."""
        owner = self.owner
        sc = owner.scene
        depth = v.depth
        rr_active = depth + 1 >= sc.integrator.rr_depth
        n = len(vrows)
        x = np.empty((n, 3))
        sinks = aovs(1)  # paths below the camera vertex never write AOVs

        def part(ab):
            a, b = ab
            m = b - a
            st = RenderStats()
            paths, shadow = path_arrays(m), shadow_rays(m)
            xp = x[a:b]
            with Timer(st, "tree_bounce"):
                n_alive, n_shadow = K.child_bounce(
                    vrows[a:b], child[a:b], salt, depth, rr_active, v.p, v.ng, v.frame, v.wo_l, v.rows_of(v.mat),
                    v.le, vkeys, roots[a:b], refs[a:b], sc.lights, sc.geo, v.mats or sc.mats, sc.extent, xp, paths,
                    shadow)
            if n_shadow:
                with Timer(st, "shadow"):
                    occ = owner.tracer.occluded(shadow.so32[:n_shadow], shadow.sd32[:n_shadow],
                                                shadow.st32[:n_shadow], scratch_tmax=True, serial=True)
                    st.rays["shadow"] += n_shadow
                    K.add_unoccluded(xp, shadow.s_idx, occ, shadow.contrib)
            if n_alive:
                blocks = getattr(owner, "blocks", None)
                if blocks is not None:
                    with self.lock:
                        blocks.observe("plain_children", paths.ref[:n_alive], paths.root[:n_alive], depth + 1)
                nodes = np.zeros(m)  # per child of the part
                self.trace_part(paths, n_alive, None, xp, sinks, depth + 1, nodes, st, write_aov=False)
                add = np.bincount(roots[a:b], weights=nodes, minlength=len(counts))
                with self.lock:
                    np.add(counts, add, out=counts)
            return st.timings, st.rays, st.vertices

        pending = owner.workers.submit(n, part)
        if wait:
            pending(owner.stats)
            return x
        return x, lambda: pending(owner.stats)
