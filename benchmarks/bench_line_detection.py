"""Detection probability of a thin feature against the number of comparisons: the pair search of
LLaT (S1.3) against pointwise gradient estimation (West 2021 style), as a plot.

A feature is a step edge (a jump: a line of zero width, infinite gradient) crossing a disk
stencil of radius R = 2 px at a random angle and a random distance from the base point (uniform
in [0, 0.9 R]). The pair search draws n pairs from {base} + 16 stratified auxiliary offsets
(the renderer's own sampler and its compiled search, metric 'hit') and detects when a pair
straddles the edge. Pointwise estimation draws n points uniformly in the disk and estimates the
gradient there by central differences of half-width h = 0.05 px (West 2021's sample rays give
one local estimate each); it detects when the estimate exceeds the threshold, i.e. when the
difference stencil straddles the edge: probability q per point, 1 - (1 - q)^n in all (S21).

    python benchmarks/bench_line_detection.py [--trials 20000] [--out benchmarks/out/line_detection.png]
"""

from __future__ import annotations

import argparse
import math
import os
import sys

import numpy as np

from nlnrc_style.kernels import line_kernels as LK
from nlnrc_style.lines.layout import Layout as L
from nlnrc_style.lines.stencil import stratified_disk

R, N_AUX, H = 2.0, 16, 0.05
COUNTS = (1, 2, 4, 8, 16, 32, 64)


def pair_search(n: int, trials: int, g) -> float:
    off = stratified_disk(g.random((trials, N_AUX)), g.random((trials, N_AUX)), N_AUX, R)
    off = np.concatenate([np.zeros((trials, 1, 2)), off], axis=1)
    phi = g.random(trials) * 2 * math.pi
    delta = g.random(trials) * 0.9 * R
    proj = off[..., 0] * np.cos(phi)[:, None] + off[..., 1] * np.sin(phi)[:, None]
    data = np.zeros((trials, L.WIDTH, N_AUX + 1))
    data[:, L.VALID] = 1.0
    data[:, L.HIT] = proj > delta[:, None]
    data[:, L.OFF:L.OFF + 2] = off.transpose(0, 2, 1)
    fired, _ = LK.search(data, LK.FULL, np.arange(trials), *LK.EVERYWHERE, g.random((trials, 1 + 2 * n)),
                         float(n), False, LK.METRIC_CODES["hit"], 1.0, 0.0, 0.0, np.zeros(1))
    return float(fired.mean())


def pointwise(n: int, trials: int, g) -> float:
    phi = g.random(trials) * 2 * math.pi
    delta = g.random(trials) * 0.9 * R
    r = R * np.sqrt(g.random((trials, n)))
    a = g.random((trials, n)) * 2 * math.pi
    proj = r * np.cos(a - phi[:, None])
    # Central differences along x and y of half-width H straddle the edge when the point is within
    # H |cos| or H |sin| of it; the gradient estimate then exceeds any finite threshold.
    reach = H * np.maximum(np.abs(np.cos(phi)), np.abs(np.sin(phi)))[:, None]
    return float((np.abs(proj - delta[:, None]) < reach).any(axis=1).mean())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--trials", type=int, default=20000)
    ap.add_argument("--out", default=os.path.join(os.path.dirname(__file__), "out", "line_detection.png"))
    args = ap.parse_args(argv)
    g = np.random.default_rng(12)
    rows = [(n, pair_search(n, args.trials, g), pointwise(n, args.trials, g)) for n in COUNTS]
    print(f"step edge in a {R:g} px disk, {N_AUX} auxiliary offsets, {args.trials} trials per point")
    print(f"{'n':>4} {'pair search':>12} {'pointwise':>10}")
    for n, p, q in rows:
        print(f"{n:>4} {p:>12.3f} {q:>10.3f}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5, 3.4))
    ns = [r[0] for r in rows]
    ax.plot(ns, [r[1] for r in rows], "o-", label="pair search (LLaT S1.3)")
    ax.plot(ns, [r[2] for r in rows], "s--", label=f"pointwise gradient, h = {H} px")
    ax.set_xscale("log", base=2)
    ax.set_xlabel("comparisons / points n")
    ax.set_ylabel("detection probability")
    ax.set_ylim(0, 1.02)
    ax.set_title("a step edge in a 2 px stencil")
    ax.legend(loc="center right", fontsize=8)
    fig.tight_layout()
    os.makedirs(os.path.dirname(os.path.abspath(args.out)), exist_ok=True)
    fig.savefig(args.out, dpi=120)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
