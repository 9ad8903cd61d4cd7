"""Speed-up of a compare reference rendered as Ray tasks against the worker count, on this
machine, and an estimate, from the measured per-task costs, of a 1080p reference on a cluster.

The reference of ``configs/cel-compare.yaml`` (its ``compare.reference_inner_samples``, at
``--spp`` spp and ``--size``): rendered in one process (2 tracing threads, the default), then as
Ray tasks on a local Ray of 1 and of 2 workers (4 tasks per worker). Every distributed image is
checked bit-identical to the one-process one. For each run it prints the wall time (Ray started
beforehand, not counted; shipping the run and the workers' first-task warm-up counted), and the
per-task costs: seconds per sample of a task on one CPU, the warm-up a worker pays on its first
task, the size of the run in the object store.

The estimate of a 1080p reference on ``--nodes`` nodes of ``--cpus-per-node`` CPUs: the samples
times the measured one-CPU cost per sample (scaled from this image: the same scene, so the same
paths per sample), divided over the CPUs, plus one worker warm-up, plus shipping the run to every
node at ``--bandwidth`` MB/s, plus the tail of the last round of tasks.

    python benchmarks/bench_cluster.py [--size 96] [--spp 4] [--nodes 32] [--cpus-per-node 2]
"""

from __future__ import annotations

import argparse
import functools
import os
import pickle
import statistics
import sys
import time

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--config", default=os.path.join(HERE, "..", "configs", "cel-compare.yaml"))
    ap.add_argument("--size", type=int, default=96)
    ap.add_argument("--spp", type=int, default=4)
    ap.add_argument("--nodes", type=int, default=32)
    ap.add_argument("--cpus-per-node", type=int, default=2)
    ap.add_argument("--bandwidth", type=float, default=100.0, help="MB/s from the driver to a node")
    ap.add_argument("--ref-spp", type=int, default=None, help="spp of the 1080p reference (default: the config's)")
    args = ap.parse_args(argv)

    import ray

    from nlnrc_style import cluster
    from nlnrc_style.render import RenderOptions
    from training.compare import REFERENCE_SEED_OFFSET, reference_exact
    from training.compare_tasks import reference_integrator
    from training.session import open_session

    s = open_session(args.config, RenderOptions(width=args.size, height=args.size), "compare")
    s.run.run_prepass()
    ex = reference_exact(s)
    factory = functools.partial(reference_integrator, ex)
    seed = s.seed + REFERENCE_SEED_OFFSET
    n_samples = args.size * args.size * args.spp
    print(f"{os.path.basename(args.config)} reference: inner samples {ex.inner_samples}, {args.size}x{args.size}, "
          f"{args.spp} spp ({n_samples:,} camera samples)")

    it = factory(s.run)
    it.warm_up()
    t0 = time.perf_counter()
    film = it.render(args.spp, seed)
    t_one = time.perf_counter() - t0
    print(f"one process, {s.run.tracer.threads} tracing threads: {t_one:7.2f} s")

    with cluster.without_tracer(s.run):
        run_bytes = len(pickle.dumps(s.run))
    rows = {}
    for w in (1, 2):
        cluster.connect(w)
        t0 = time.perf_counter()
        res = cluster.render_distributed(s.run, factory, workers=w, spp=args.spp, seed=seed)
        wall = time.perf_counter() - t0
        same = all(np.array_equal(getattr(res.film, k), getattr(film, k))
                   for k in ("rgb", "albedo", "normal", "depth", "count"))
        secs = [t["seconds"] for t in res.tasks]
        first = {}
        for t in res.tasks:  # a worker's first task (lowest index it ran) pays its warm-up
            first.setdefault(t["pid"], t)
        rest = [t["seconds"] / (t["pixels"][1] - t["pixels"][0]) for t in res.tasks if t not in first.values()]
        px0 = res.tasks[0]["pixels"][1] - res.tasks[0]["pixels"][0]
        per_px = statistics.median(rest) if rest else min(secs) / px0
        warm = statistics.median([t["seconds"] - per_px * (t["pixels"][1] - t["pixels"][0]) for t in first.values()])
        rows[w] = (wall, per_px / args.spp, max(warm, 0.0))
        print(f"Ray, {w} worker{'s' if w > 1 else ''}, {len(res.tasks)} tasks: {wall:7.2f} s "
              f"(speed-up {rows[1][0] / wall:.2f}x over 1 worker, {t_one / wall:.2f}x over one process); "
              f"bit-identical: {same}; task seconds {min(secs):.2f}-{max(secs):.2f}")
        ray.shutdown()

    per_sample = statistics.mean(r[1] for r in rows.values())
    warm = max(r[2] for r in rows.values())
    print(f"per-task costs: {per_sample * 1e6:.1f} us per sample on one CPU, worker warm-up {warm:.2f} s, "
          f"run in the object store {run_bytes / 1e6:.2f} MB")

    ref_spp = args.ref_spp or s.side.compare.reference_spp
    cpus = args.nodes * args.cpus_per_node
    samples = 1920 * 1080 * ref_spp
    compute = samples * per_sample
    tasks = cluster.TASKS_PER_WORKER * cpus
    ship = run_bytes / 1e6 / args.bandwidth * args.nodes  # the driver sends the run to every node
    tail = compute / tasks  # the last task's length when a round does not come out even
    total = compute / cpus + warm + ship + tail
    print(f"estimate, 1080p reference at {ref_spp} spp ({samples:,} samples) on {args.nodes} nodes x "
          f"{args.cpus_per_node} CPUs ({cpus} CPUs, {tasks} tasks): {compute / 3600:.1f} CPU-hours -> "
          f"{compute / cpus / 60:.1f} min of tasks + {warm:.0f} s warm-up + {ship:.1f} s shipping "
          f"+ {tail / 60:.1f} min tail = about {total / 60:.0f} min "
          f"(one process on this machine: {samples * per_sample / 2 / 3600:.1f} h at 2 CPUs)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
