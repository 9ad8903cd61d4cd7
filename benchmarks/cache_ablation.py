"""Cache settings against error: train a run config's cache and print the cached render's relMSE
after each training budget (and the relMSE of the unstylized I at the first hit).

Each ``--set`` changes the run config (e.g. ``cache.network.n_hidden_layers=2``,
``training.td_lambda=0.6``, ``cache.optimizer.decay=0.95``); run the script once per variant
and compare the lines. The styled error is against ``--reference`` (an EXR, e.g. the
``reference.exr`` a ``compare`` run wrote) or against an exact render with the config's
``compare.reference_*`` settings; the unstylized error is against a plain path-traced image
(``--plain-spp`` spp) of the same scene.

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
from nlnrc_style.render import RenderOptions
from training.compare import rel_mse
from training.session import open_session
from training.trainer import Trainer


def render(integrator, spp, seed):
    integrator.warm_up()
    return integrator.render(spp, seed, stats=RenderStats()).images()["rgb"]


class _Unstyled(CachedIntegrator):
    """The cached render without styles: the cache's I at the first rough vertex."""

    def apply_styles(self, style, I, rec):
        return I.copy()


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("config")
    ap.add_argument("--iterations", default="50,100,200,400", help="training budgets, comma-separated")
    ap.add_argument("--reference", default=None, help="reference EXR of the styled image")
    ap.add_argument("--plain-spp", type=int, default=1024, help="spp of the unstylized path-traced image")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE")
    args = ap.parse_args(argv)
    over = {k: yaml.safe_load(v) for k, v in (kv.split("=", 1) for kv in args.set)}
    s = open_session(args.config, RenderOptions(overrides=over))
    cmp = s.side.compare
    if args.reference:
        ref = read_exr_rgb(args.reference)
    else:
        ex = s.cfg.exact.model_copy(update={"inner_samples": cmp.reference_inner_samples or s.cfg.exact.inner_samples})
        ref = render(PathTreeIntegrator(s.scene, s.tracer, s.styleset, ex), cmp.reference_spp, s.seed + 1000)
    plain = render(PathTracer(s.scene, s.tracer), args.plain_spp, 77)
    light = plain.mean(axis=2) >= 2.0  # emitters seen directly: left out of the mean bias
    print(f"{args.config} {' '.join(args.set)}")
    print(" iterations  train s   relMSE  I relMSE  I mean bias")
    with tempfile.TemporaryDirectory() as run_dir:
        tr = Trainer(s, run_dir)
        for it in sorted(int(x) for x in args.iterations.split(",")):
            tr.run(it, progress=False)
            ci = CachedIntegrator(s.scene, s.tracer, s.styleset, s.cfg.exact, tr.cache, s.side.cached.gather)
            img = render(ci, cmp.cached_spp, s.seed)
            un = render(_Unstyled(s.scene, s.tracer, s.styleset, s.cfg.exact, tr.cache, 0), 4, s.seed)
            bias = np.mean(un[~light]) / np.mean(plain[~light]) - 1.0
            print(f"{it:>11} {tr.train_seconds:8.1f} {rel_mse(img, ref):8.5f} {rel_mse(un, plain):9.5f} "
                  f"{bias:+12.4f}", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
