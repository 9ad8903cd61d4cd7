"""Image-space tone: inversion queries per second (search plus fit) on one core, and the anchor
prepass against one sample per pixel of the plain render.

For each config it renders 1 spp in ``--mode exact`` while recording every batch of vertices the
renderer lifts (positions, directions, tone states, pixels), then replays those batches through
``Lifter.lift`` with numba on one thread: the queries are the ones a render makes (closed-form
vertices included, counted separately). It prints queries/s over the vertices that needed a
search, the mix of inversion methods, and the prepass time next to a 1 spp plain render of the
same scene (the two alternate; the ratio is the median of the pairs'), and the rays each traced
(the prepass's projection paths against the plain sample's camera, bounce and shadow rays).
Targets: >= 200k queries/s on one core; prepass <= one plain sample per pixel.

    python benchmarks/bench_tone_inversion.py [configs ...] [--width 320]
"""

from __future__ import annotations

import argparse
import os
import time

import numba
import numpy as np

from nlnrc_style.integrators import PathTracer, PathTreeIntegrator, RenderStats
from nlnrc_style.kernels import tone_fit as TF
from nlnrc_style.render import RenderOptions
from nlnrc_style.resolved_run import resolve_run
from nlnrc_style.tone import lift as L
from nlnrc_style.tone.anchors import build_anchors

HERE = os.path.dirname(os.path.abspath(__file__))
DEFAULT = [os.path.join(HERE, "..", "configs", c) for c in ("tone-ggx-sweep.yaml", "tone-hatching-mirrors.yaml",
                                                             "tone-halftone-mirror-glass.yaml")]


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("configs", nargs="*", default=DEFAULT)
    ap.add_argument("--width", type=int, default=None, help="film width (height scaled); default: the config's")
    ap.add_argument("--repeat", type=int, default=9,
                    help="runs of each timing (the best is kept; prepass and plain alternate)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="override a run-config key, e.g. tone.candidates=8")
    args = ap.parse_args(argv)
    print(f"{'config':32s} {'res':>9s} {'queries':>9s} {'searched':>9s} {'kq/s 1 core':>11s} "
          f"{'prepass s':>9s} {'1spp plain s':>12s} {'ratio':>6s} {'rays pre/plain':>14s}  methods")
    for path in args.configs:
        over = dict(kv.split("=", 1) for kv in args.set)
        height = None
        if args.width is not None:  # the config's aspect ratio kept
            film = resolve_run(path, RenderOptions(progress=False, overrides=over or None), "render").scene
            height = max(1, round(film.height * args.width / film.width))
        run = resolve_run(path, RenderOptions(width=args.width, height=height, progress=False, overrides=over or None),
                          "render")
        sc = run.scene
        keep = run.styleset.lifted_shapes()  # as the renderer calls it: anchors on tone-styled shapes only
        anchors = build_anchors(sc, run.tracer, run.cfg.tone, keep=keep)  # compiles the kernels
        plain = PathTracer(sc, run.tracer)
        plain.warm_up()
        # Prepass and plain sample alternate, so each pair sees the same machine: the ratio is the
        # median of the pairs' ratios, the seconds the best of each.
        t_pre, t_plain, pairs = np.inf, np.inf, []
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            anchors = build_anchors(sc, run.tracer, run.cfg.tone, keep=keep)
            t1 = time.perf_counter()
            st = RenderStats()
            plain.render(1, 0, stats=st)
            t2 = time.perf_counter()
            t_pre, t_plain = min(t_pre, t1 - t0), min(t_plain, t2 - t1)
            pairs.append((t1 - t0) / (t2 - t1))
        plain_rays = sum(st.rays.values())
        run.styleset.bind_prepass({run.styleset._anchor_key(): anchors})
        calls = []
        orig = L.Lifter.lift

        def record(self, *a, _orig=orig, _calls=calls):
            _calls.append([np.array(x, copy=True) if isinstance(x, np.ndarray) else x for x in a])
            return _orig(self, *a)

        L.Lifter.lift = record
        try:
            it = PathTreeIntegrator(sc, run.tracer, run.styleset, run.cfg.exact)
            it.render(1, 0, stats=RenderStats()).images()
        finally:
            L.Lifter.lift = orig
        lifter = L.Lifter(sc, anchors, run.cfg.tone)
        numba.set_num_threads(1)
        lifter.lift(*calls[0])  # compiled already; warm caches
        lifter.counts[:] = 0
        best = np.inf
        for _ in range(args.repeat):
            lifter.counts[:] = 0
            t0 = time.perf_counter()
            for c in calls:
                lifter.lift(*c)
            best = min(best, time.perf_counter() - t0)
        numba.set_num_threads(numba.config.NUMBA_NUM_THREADS)
        n = int(lifter.counts.sum())
        searched = n - int(lifter.counts[TF.CLOSED_FORM])
        mix = ", ".join(f"{TF.METHOD_NAMES[i]} {c / max(n, 1):.0%}" for i, c in enumerate(lifter.counts) if c)
        name = os.path.basename(path)
        print(f"{name:32s} {sc.width:4d}x{sc.height:<4d} {n:9d} {searched:9d} {searched / best / 1e3:11.0f} "
              f"{t_pre:9.3f} {t_plain:12.3f} {np.median(pairs):6.2f} {anchors.rays / plain_rays:14.2f}  {mix}")


if __name__ == "__main__":
    main()
