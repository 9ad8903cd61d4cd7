"""Cost of the SRE path tree against the inner sample count N, and its rays/s against the base
path tracer's, in one run.

Cel shading (SRE S5.2) on the Cornell box, styled at the first vertex only (``then: disable``,
so children are ordinary paths): for N = 1, 4, 16, 64 it prints rays traced, seconds, rays/s
and the mean absolute error against an N = 256 reference with the same camera samples. The
base path tracer renders the same scene with 16x the samples (about the ray count of N = 16),
between the path tree's runs (its time is the best of those runs). Each path-tree time is the
best of 3 runs.

Target: path-tree rays/s >= 80 % of the base tracer's. The ratio lines time each N right after
a base run, three pairs, at about the base run's ray budget (N = 4 at 4x the spp: at the table's
spp it traces 4.6x fewer rays than the base run, 0.15-0.3 s, so its rays/s there weighs the
fixed costs of a render and the machine's noise more); the median pair counts. They also print
the older figure: the best of each N's table runs over the best of all base runs.

    python benchmarks/bench_path_tree.py [--size 128] [--spp 4]
"""

from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np

from nlnrc_style.integrators import PathTracer, PathTreeIntegrator, RenderStats
from nlnrc_style.render import BUILTIN_DIR
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.scene.loader import load_scene_dict, read_config_file
from nlnrc_style.styles import make_style
from nlnrc_style.styles.binding import BindingSpec, StyleSet
from nlnrc_style.tracing import EmbreeTracer


def run(integrator, spp, seed=0, repeat=1):
    """Render ``repeat`` times; the best time (least disturbed by the shared machine) counts."""
    best = None
    for _ in range(repeat):
        st = RenderStats()
        t0 = time.perf_counter()
        img = integrator.render(spp, seed, stats=st).images()
        t = time.perf_counter() - t0
        best = t if best is None else min(best, t)
    return img, best, sum(st.rays.values())


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=128)
    ap.add_argument("--spp", type=int, default=4)
    args = ap.parse_args(argv)
    d = read_config_file(os.path.join(BUILTIN_DIR, "cornell-box.yaml"))
    d["sensor"]["film"]["width"] = d["sensor"]["film"]["height"] = args.size
    scene = load_scene_dict(d)
    tracer = EmbreeTracer(scene)
    cel = make_style({"type": "cel", "thresholds": [0.15, 0.5], "levels": [0.05, 0.3, 0.8]}, "cel", "cel")
    ss = StyleSet(scene, {"cel": cel}, [BindingSpec("cel", bsdf=b, then="disable") for b in ("white", "red", "green")],
                  None)

    def tree(n):
        it = PathTreeIntegrator(scene, tracer, ss, ExactConfig(inner_samples=[n]))
        it.warm_up()
        return it

    base = PathTracer(scene, tracer)
    base.warm_up()
    ref, t_ref, _ = run(tree(256), args.spp)
    print(f"reference: N = 256, {args.spp} spp, {args.size}x{args.size}: {t_ref:.1f} s")
    print(f"{'N':>4} {'rays':>11} {'seconds':>8} {'Mrays/s':>8} {'nodes/spl':>9} {'MAE vs ref':>11}")
    rates = {}
    # Each N's best of 3 runs, with the base tracer (on about the ray count of N = 16) run
    # between them: its best comes from the same stretch of time as the path tree's.
    t_b, rays_b = None, 0
    for n in (1, 4, 16, 64):
        img, t, rays = run(tree(n), args.spp, repeat=3)
        rates[n] = rays / t
        mae = np.abs(img["rgb"] - ref["rgb"]).mean()
        print(f"{n:>4} {rays:>11,} {t:>8.2f} {rays / t / 1e6:>8.2f} {img['tree_nodes'].mean():>9.1f} {mae:>11.5f}")
        _, tb, rays_b = run(base, args.spp * 16, repeat=2)
        t_b = tb if t_b is None else min(t_b, tb)
    rate_b = rays_b / t_b
    print(f"base path tracer: {rays_b:,} rays in {t_b:.2f} s = {rate_b / 1e6:.2f} Mrays/s")
    # The ratios: each N against the base run right before it, at about the base's ray budget
    # (N = 4 at 4x the spp), three pairs each; the median pair counts.
    for n in (4, 16, 64):
        spp_n = args.spp * (4 if n == 4 else 1)
        it = tree(n)
        pairs = []
        for _ in range(3):
            _, tb, rb = run(base, args.spp * 16)
            _, t, rays = run(it, spp_n)
            pairs.append((rays / t) / (rb / tb))
        print(f"path tree N = {n:>2} at {spp_n} spp ({rays:,} rays): rays/s / base rays/s = {np.median(pairs):.2f} "
              f"(target >= 0.80; pairs {', '.join(f'{q:.2f}' for q in pairs)}); best of each at {args.spp} spp: "
              f"{rates[n] / rate_b:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
