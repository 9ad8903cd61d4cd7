"""One compiled pass from a batch of path vertices to their image coordinates (S2.3, S2.5): the
anchor search of :mod:`.tone_kernels` and the local fit of :mod:`.tone_fit` per query, with the
candidates gathered into per-chunk scratch (no (n, k) index, position and film-position arrays
between the two, and no Python between them)."""

from __future__ import annotations

import numba as nb
import numpy as np

from . import JIT
from . import tone_fit as TF
from . import tone_kernels as TK

_CHUNK = TK._CHUNK  # queries per parallel chunk (each with its own scratch)


@nb.njit(parallel=True, **JIT)
def invert_batch(q_node, x, xp, nrm, s0, r_px, kmax, metric, method, pos, prev, s, node_start, node_count, tree_base,
                 tree_leaves, tree, s_out, used, ext):
    """Image coordinates of n queries (arguments as :func:`.tone_kernels.select_candidates`;
    ``nrm`` also the fit's chart normal, ``method`` a :mod:`.tone_fit` code).

    s_out : (n, 2) pixels, written where candidates were found (other rows untouched) ; used :
    (n,) int8 the method that inverted each (FIRST_EDGE: no candidate) ; ext : (n,) bool
    extrapolated. Same results as select_candidates followed by fit_batch."""
    TF._check_method(method)
    r2 = r_px * r_px
    k2 = TK.search_list_length(kmax, metric)
    cap = TK.queue_capacity(tree_leaves)
    n_chunks = (len(q_node) + _CHUNK - 1) // _CHUNK
    for ch in nb.prange(n_chunks):
        best_d, best_i, hk, hv, u, sel = TK.search_scratch(k2, cap)
        P = np.empty((kmax, 3))
        S = np.empty((kmax, 2))
        pu = np.empty(kmax)
        pv = np.empty(kmax)
        wt = np.empty(kmax)
        order = np.empty(kmax, np.int64)
        mat = np.empty(TF.WORK_MAT)
        rows = np.empty((_CHUNK, kmax), np.int64)
        found = np.empty(_CHUNK, np.int64)
        q0, q1 = ch * _CHUNK, min(len(q_node), (ch + 1) * _CHUNK)
        # the chunk's searches, then its fits: one loop of both ran the search 1.3x slower
        for q in range(q0, q1):
            m = TK.select_one(q, q_node, x, xp, nrm, s0, r2, kmax, k2, metric, pos, prev, s, node_start, node_count,
                              tree_base, tree_leaves, tree, best_d, best_i, hk, hv, u, sel)
            found[q - q0] = m
            for j in range(m):
                rows[q - q0, j] = sel[j]
        for q in range(q0, q1):
            m = found[q - q0]
            if m == 0:
                used[q] = TF.FIRST_EDGE
                ext[q] = False
                continue
            for j in range(m):
                i = rows[q - q0, j]
                P[j, 0], P[j, 1], P[j, 2] = pos[i, 0], pos[i, 1], pos[i, 2]
                S[j, 0], S[j, 1] = s[i, 0], s[i, 1]
            uq, eq = TF._fit_point(P, S, m, x[q], nrm[q], method, s_out[q], pu, pv, wt, order, mat)
            used[q] = uq
            ext[q] = eq
