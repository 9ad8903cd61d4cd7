"""Neural cache throughput inside the renderer against the raw MLP on the same batches, in one run.

* inference: queries/s of the cached render's cache stage (vertex records -> features ->
  EMA network -> radiance) against ``model(x)`` on as many inputs as ready tensors (best of 3
  renders against best of 3 raw calls);
* training: samples/s of the trainer's steps (batch gather from the vertex buffer + Adam + EMA)
  against ``train_step`` on ready tensors of the same size.
Targets: >= 70 % of raw for both.

    python benchmarks/bench_cache.py [--size 64]
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from nlnrc_style.integrators import CachedIntegrator, RenderStats
from nlnrc_style.render import RenderOptions
from training.session import open_session
from training.trainer import Trainer


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--size", type=int, default=64)
    ap.add_argument("--config", default="configs/cel-cornell.yaml")
    args = ap.parse_args(argv)
    torch.set_num_threads(2)
    s = open_session(args.config, RenderOptions(width=args.size, height=args.size))
    tr = Trainer(s, "/tmp/nlnrc-bench-cache")
    for _ in range(3):
        tr.iterate()  # warm up kernels and torch
    # Training inside the trainer: time only the optimisation part of iterations.
    t = s.side.training
    tp = tr.sampler.training_paths(t.paths_per_iter, t.seed, 10**6)
    x = torch.from_numpy(tr.cache.spec.build(tp.records))
    fac = tr.cache.factors(tp.records)
    pred = tr.cache.predict(x, use_ema=False, factors=fac).numpy().astype(np.float64)
    y = torch.from_numpy(tr.sampler.targets(tp, pred).astype(np.float32))
    gen = np.random.default_rng(0)
    steps = 40
    t0 = time.perf_counter()
    for _ in range(steps):
        idx = torch.from_numpy(gen.integers(0, len(y), t.batch_size))
        tr.cache.train_step(x[idx], y[idx], None if fac is None else (fac[0][idx], fac[1][idx]))
    t_in = time.perf_counter() - t0
    xb, yb = x[: t.batch_size].clone(), y[: t.batch_size].clone()
    t0 = time.perf_counter()
    for _ in range(steps):
        tr.cache.train_step(xb, yb)
    t_raw = time.perf_counter() - t0
    n = steps * t.batch_size
    print(f"training: trainer {n / t_in / 1e6:.3f} M samples/s, raw train_step {n / t_raw / 1e6:.3f} M samples/s, "
          f"ratio {t_raw / t_in:.2f} (target >= 0.70)")
    # Inference inside the cached render.
    ci = CachedIntegrator(s.scene, s.tracer, s.styleset, s.cfg.exact, tr.cache, s.side.cached.gather)
    ci.warm_up()
    # Best of 3 for both sides: the first full-size call of either pays one-time costs (page
    # faults of new buffers, allocator growth) that the other would then be spared.
    tq = t_raw = None
    for _ in range(3):
        ci.cache_queries = 0
        st = RenderStats()
        ci.render(2, 0, stats=st)
        q, t = ci.cache_queries, st.timings["cache_query"]
        tq = t if tq is None else min(tq, t)
    xs = torch.rand(q, tr.cache.spec.width)
    for _ in range(3):
        t0 = time.perf_counter()
        tr.cache.predict(xs)
        t = time.perf_counter() - t0
        t_raw = t if t_raw is None else min(t_raw, t)
    print(f"inference: cached render {q / tq / 1e6:.3f} M queries/s ({q} queries), raw model "
          f"{q / t_raw / 1e6:.3f} M queries/s, ratio {t_raw / tq:.2f} (target >= 0.70)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
