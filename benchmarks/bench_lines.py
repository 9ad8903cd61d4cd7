"""Cost of feature lines: the pair search against the plain render and the West 2021 baseline.

The Cornell box at --size (default 256) with ``--types`` line types (default 2: depth
silhouettes and normal creases; 3 adds shape outlines, 4 shadow lines), N_aux = 16 auxiliary
paths and n = 16 comparisons per type,
detected at the first vertex: the plain render without lines, lines by the pair search
(``method: pairs``) and West 2021's base-vs-auxiliary comparisons (``method: west2021``) at the same
N_aux. The three run alternately, best of --repeat runs each, in one process. Printed: seconds,
rays (auxiliary rays counted) and rays/s of each, and the two targets of issue 12:

* lines time / West 2021 time <= 1.25;
* lines rays/s / plain rays/s >= 0.7.

    python benchmarks/bench_lines.py [--size 256] [--spp 8] [--repeat 3]
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import time

from nlnrc_style.integrators import PathTracer, PathTreeIntegrator, RenderStats
from nlnrc_style.lines.style import FeatureLines  # noqa: F401  (registers feature_lines)
from nlnrc_style.render import BUILTIN_DIR
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.scene.loader import load_scene_dict, read_config_file
from nlnrc_style.styles import make_style
from nlnrc_style.styles.binding import StyleSet
from nlnrc_style.tracing import EmbreeTracer

TYPES = [
    {"name": "silhouette", "metric": "depth", "stencil": {"type": "disk", "radius": 2.0}, "comparisons": 16,
     "appearance": {"type": "constant", "colour": [0, 0, 0]}},
    {"name": "crease", "metric": "normal", "threshold": 10.0, "min_difference": 30.0,
     "stencil": {"type": "disk", "radius": 1.5}, "comparisons": 16,
     "appearance": {"type": "constant", "colour": [0.05, 0.05, 0.2]}},
    {"name": "outline", "metric": "shape", "stencil": {"type": "disk", "radius": 2.0}, "comparisons": 16,
     "appearance": {"type": "constant", "colour": [0.2, 0, 0]}},
    {"name": "shadow", "metric": "shadow", "stencil": {"type": "disk", "radius": 2.0}, "comparisons": 16,
     "appearance": {"type": "constant", "colour": [0, 0, 0.3]}},
]


def timed(integrator, spp, repeat):
    """Best time of ``repeat`` renders and the rays of one (auxiliary rays included)."""
    best, rays = None, 0
    for _ in range(repeat):
        st = RenderStats()
        t0 = time.perf_counter()
        integrator.render(spp, 0, stats=st)
        t = time.perf_counter() - t0
        best = t if best is None else min(best, t)
        rays = sum(st.rays.values())
    return best, rays


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--types", type=int, default=2, choices=(1, 2, 3, 4),
                    help="line types: silhouette, crease, outline, shadow (the first N)")
    ap.add_argument("--n-aux", type=int, default=16)
    args = ap.parse_args(argv)
    d = read_config_file(os.path.join(BUILTIN_DIR, "cornell-box.yaml"))
    d["sensor"]["film"]["width"] = d["sensor"]["film"]["height"] = args.size
    scene = load_scene_dict(d)
    tracer = EmbreeTracer(scene)

    def lines(method):
        p = {"types": copy.deepcopy(TYPES[:args.types]), "n_aux": args.n_aux, "method": method,
             "reference_width": None}
        style = make_style({"type": "feature_lines", **p}, "lines", "lines")
        ss = StyleSet(scene, {"lines": style}, [], None, tests=["lines"])
        it = PathTreeIntegrator(scene, tracer, ss, ExactConfig(inner_samples=[1]))
        it.warm_up()
        return it

    runs = {"plain": PathTracer(scene, tracer), "pairs": lines("pairs"), "west2021": lines("west2021")}
    runs["plain"].warm_up()
    best = {k: (None, 0) for k in runs}
    for _ in range(args.repeat):
        for k, it in runs.items():
            t, rays = timed(it, args.spp, 1)
            if best[k][0] is None or t < best[k][0]:
                best[k] = (t, rays)
    print(f"Cornell box {args.size}x{args.size}, {args.spp} spp, {args.types} line type(s), N_aux = {args.n_aux}, "
          f"n = 16, best of {args.repeat}")
    print(f"{'render':>10} {'seconds':>8} {'rays':>12} {'Mrays/s':>8}")
    for k, (t, rays) in best.items():
        print(f"{k:>10} {t:>8.2f} {rays:>12,} {rays / t / 1e6:>8.2f}")
    t_p, r_p = best["plain"]
    t_l, r_l = best["pairs"]
    t_w, _ = best["west2021"]
    print(f"lines time / West 2021 time = {t_l / t_w:.2f} (target <= 1.25)")
    print(f"lines rays/s / plain rays/s = {(r_l / t_l) / (r_p / t_p):.2f} (target >= 0.70)")
    print(f"lines time / plain time = {t_l / t_p:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
