"""Throughput of the tone inversion fits (fit_batch) on one thread.

For k = 8 and 16 candidates per query (random non-planar clouds around each query, image
coordinates an affine map of the positions plus noise, chart normals random), prints the rows/s
of ``fit_batch`` for each method (MLS_LINEAR first: the one the target is about). Each figure is
the best of ``--repeat`` runs over ``--rows`` queries. Target: the whole inversion (search plus
fit) >= 200k queries/s on one core, so the fit alone should be well above that.

    python benchmarks/bench_tone_fit.py [--rows 200000] [--repeat 5] [--all]
"""

from __future__ import annotations

import argparse
import time

import numba
import numpy as np

from nlnrc_style.kernels import tone_fit as tf


def rows(rng, n, k):
    Y = rng.normal(size=(n, 3)) * 10.0
    P = Y[:, None, :] + rng.normal(size=(n, k, 3)) * np.array([1.0, 1.0, 0.2])
    A = rng.normal(size=(3, 2)) * 100.0
    S = P @ A + 500.0 + rng.normal(size=(n, k, 2))
    N = rng.normal(size=(n, 3))
    N /= np.linalg.norm(N, axis=1, keepdims=True)
    count = np.full(n, k, np.int64)
    return P, S, count, Y, N


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rows", type=int, default=200_000)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--all", action="store_true", help="every method, not only MLS_LINEAR")
    args = ap.parse_args(argv)
    numba.set_num_threads(1)
    rng = np.random.default_rng(0)
    methods = range(7) if args.all else [tf.MLS_LINEAR]
    for k in (8, 16):
        data = rows(rng, args.rows, k)
        for m in methods:
            tf.fit_batch(*(a[:10] for a in data), m)  # compile / load from cache
            best = np.inf
            for _ in range(args.repeat):
                t0 = time.perf_counter()
                _, used, _ = tf.fit_batch(*data, m)
                best = min(best, time.perf_counter() - t0)
            share = np.mean(used == m)
            print(f"k={k:2d} {tf.METHOD_NAMES[m]:14s} {args.rows / best / 1e3:8.0f} k rows/s "
                  f"({1e9 * best / args.rows:6.0f} ns/row, {100 * share:5.1f} % used as asked), 1 thread")


if __name__ == "__main__":
    main()
