"""Cache settings against error: train a run config's cache and print the cached render's relMSE
after each training budget (and the relMSE of the unstylized I at the first hit).

Each ``--set`` changes the run config (e.g. ``cache.network.n_hidden_layers=2``,
``training.td_lambda=0.6``, ``cache.optimizer.decay=0.95``); each ``--sweep KEY=V1,V2,...``
makes one variant per value, and ``--workers N`` (a local Ray) or ``--cluster ADDRESS`` trains
the variants as Ray tasks at once, each on one CPU (tracing and torch threads 1).

The styled error is against ``--reference`` (an EXR, e.g. the ``reference.exr`` a ``compare``
run wrote) or against an exact render with the config's ``compare.reference_*`` settings; the
unstylized error is against a plain path-traced image (``--plain-spp`` spp) of the same scene.
Variants that share a scene and styles share those images.

    python benchmarks/cache_ablation.py configs/cel-compare.yaml --iterations 50,100,200,400 \\
        --reference runs/cel-compare-final/reference.exr --set cache.network.n_hidden_layers=2
"""

from __future__ import annotations

import argparse
import sys
import tempfile

import numpy as np
import yaml

from nlnrc_style.integrators import CachedIntegrator, PathTracer, PathTreeIntegrator, RenderStats
from nlnrc_style.outputs import read_exr_rgb
from nlnrc_style.render import RenderOptions, config_hash
from training.compare import reference_key, rel_mse
from training.compare_tasks import one_cpu, warm_up_training
from training.session import open_session
from training.sweeps import parse_sweeps
from training.trainer import Trainer


def render(integrator, spp, seed):
    integrator.warm_up()
    return integrator.render(spp, seed, stats=RenderStats()).images()["rgb"]


class _Unstyled(CachedIntegrator):
    """The cached render without styles: the cache's I at the first rough vertex."""

    def apply_styles(self, style, I, rec):
        return I.copy()


def variant_rows(s, ref, plain, iterations) -> list[str]:
    """Train variant ``s`` (a Session) through ``iterations`` and give its table rows."""
    cmp = s.side.compare
    light = plain.mean(axis=2) >= 2.0  # emitters seen directly: left out of the mean bias
    rows = []
    with tempfile.TemporaryDirectory() as run_dir:
        tr = Trainer(s, run_dir)
        for it in iterations:
            tr.run(it, progress=False)
            ci = CachedIntegrator(s.scene, s.tracer, s.styleset, s.cfg.exact, tr.cache, s.side.cached.gather)
            img = render(ci, cmp.cached_spp, s.seed)
            un = render(_Unstyled(s.scene, s.tracer, s.styleset, s.cfg.exact, tr.cache, 0), 4, s.seed)
            bias = np.mean(un[~light]) / np.mean(plain[~light]) - 1.0
            rows.append(f"{it:>11} {tr.train_seconds:8.1f} {rel_mse(img, ref):8.5f} {rel_mse(un, plain):9.5f} "
                        f"{bias:+12.4f}")
    return rows


def variant_task(s, ref, plain, iterations) -> list[str]:
    """:func:`variant_rows` as a Ray task, on the one CPU it holds (tracing and torch threads 1)."""
    s = one_cpu(s)
    warm_up_training(s)
    return variant_rows(s, ref, plain, iterations)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--iterations", default="50,100,200,400", help="training budgets, comma-separated")
    ap.add_argument("--reference", default=None, help="reference EXR of the styled image")
    ap.add_argument("--plain-spp", type=int, default=1024, help="spp of the unstylized path-traced image")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    ap.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                    help="one variant per value (the product of several keys)")
    ap.add_argument("--workers", type=int, default=None, help="run the variants as Ray tasks on a local Ray")
    ap.add_argument("--cluster", default=None, metavar="ADDRESS", help="run them on the Ray cluster at ADDRESS")
    args = ap.parse_args(argv)
    over = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    variants = parse_sweeps(args.sweep, over)
    sessions = [open_session(args.config, RenderOptions(overrides={**over, **v})) for v in variants]
    iterations = sorted(int(x) for x in args.iterations.split(","))
    refs, plains = {}, {}  # per reference key / scene: variants of cache settings share them
    inputs = []
    for s in sessions:
        key = reference_key(s)
        if key not in refs:
            if args.reference:
                refs[key] = read_exr_rgb(args.reference)
            else:
                cmp = s.side.compare
                ex = s.cfg.exact.model_copy(update={"inner_samples": cmp.reference_inner_samples
                                                    or s.cfg.exact.inner_samples})
                refs[key] = render(PathTreeIntegrator(s.scene, s.tracer, s.styleset, ex), cmp.reference_spp,
                                   s.seed + 1000)
        scene_key = config_hash(s.run.scene_dict)
        if scene_key not in plains:
            plains[scene_key] = render(PathTracer(s.scene, s.tracer), args.plain_spp, 77)
        inputs.append((s, refs[key], plains[scene_key]))
    if args.workers is not None or args.cluster is not None:
        from nlnrc_style import cluster

        ray = cluster.connect(args.workers, args.cluster)
        task = ray.remote(num_cpus=1, max_retries=cluster.TASK_RETRIES)(variant_task)
        futures = [task.remote(cluster.put_run(ray, s, s.run), ref, plain, iterations) for s, ref, plain in inputs]
        results = cluster.run_tasks(ray, futures, "ablation variant")
    else:
        results = [variant_rows(s, ref, plain, iterations) for s, ref, plain in inputs]
    for v, rows in zip(variants, results, strict=True):
        print(f"{args.config} {' '.join(args.set)} {' '.join(f'{k}={x}' for k, x in v.items())}")
        print(" iterations  train s   relMSE  I relMSE  I mean bias")
        for r in rows:
            print(r, flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
