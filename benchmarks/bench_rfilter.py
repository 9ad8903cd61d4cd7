"""Cost of the sampled reconstruction filters: the built-in Cornell box (256x256, max_depth 8)
rendered with the pixel box and with the gaussian (its default, Mitsuba's), alternating, in one
run. Prints each filter's samples/s (best of ``--repeat``) and the gaussian / box time ratio.

    python benchmarks/bench_rfilter.py [--spp 32] [--size 256] [--repeat 5]
"""

from __future__ import annotations

import argparse
import os
import time

from nlnrc_style.integrators import PathTracer
from nlnrc_style.render import BUILTIN_DIR
from nlnrc_style.scene.loader import load_scene_dict, read_config_file
from nlnrc_style.tracing import EmbreeTracer


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=32)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=5)
    a = ap.parse_args()
    tracers = {}
    for name, rf in (("box", {"type": "box"}), ("gaussian", {"type": "gaussian"})):
        d = read_config_file(os.path.join(BUILTIN_DIR, "cornell-box.yaml"))
        d["sensor"]["film"].update(width=a.size, height=a.size, rfilter=rf)
        sc = load_scene_dict(d)
        pt = PathTracer(sc, EmbreeTracer(sc))
        pt.warm_up()
        tracers[name] = pt
    best = {k: float("inf") for k in tracers}
    for _ in range(a.repeat):
        for k, pt in tracers.items():
            t0 = time.perf_counter()
            pt.render(a.spp, seed=1)
            best[k] = min(best[k], time.perf_counter() - t0)
    n = a.size * a.size * a.spp
    for k, t in best.items():
        print(f"{k:9s}: {t:7.4f} s  {n / t / 1e6:6.3f} M samples/s")
    print(f"gaussian / box time: {best['gaussian'] / best['box']:.3f} (best of {a.repeat}, alternating)")


if __name__ == "__main__":
    main()
