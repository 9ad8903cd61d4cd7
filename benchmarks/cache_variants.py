"""Train cache variants of one run config and score their cached renders against a reference.

    python benchmarks/cache_variants.py CONFIG REFERENCE.exr --budgets 50,100,200 \
        --variant base= --variant lambda1=training.td_lambda=1 ...

Each variant is a name and ``--set``-style overrides (``key=value`` separated by ``;``). For each
variant the cache trains up to each budget (iterations, accumulated), renders cached at
``--spp`` and prints: training seconds, render seconds, relMSE of the styled image and of the
cached I (against the reference EXR's ``inner_I_*`` channels, when it has them). The reference
is an exact render written by ``nlnrc-style compare`` (``reference.exr`` of its run folder).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import yaml

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from nlnrc_style.render import RenderOptions  # noqa: E402
from training.cached import cached_integrator  # noqa: E402
from training.compare import emitter_margin_mask, read_reference, reference_key, rel_mse, rel_mse_off  # noqa: E402
from training.diagnostics import i_diagnosis, inner_maps, summary  # noqa: E402
from training.session import open_session  # noqa: E402
from training.trainer import Trainer  # noqa: E402


def _overrides(spec: str) -> dict:
    out = {}
    for kv in filter(None, spec.split(";")):
        k, v = kv.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config")
    ap.add_argument("reference")
    ap.add_argument("--budgets", default="50,100,200")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--variant", action="append", default=[], help="name=key=value;key=value")
    args = ap.parse_args()
    budgets = [int(b) for b in args.budgets.split(",")]
    for var in args.variant or ["base="]:
        name, _, spec = var.partition("=")
        s = open_session(args.config, RenderOptions(overrides=_overrides(spec)), "compare")
        s.run.run_prepass()
        ref, ref_imgs, _ = read_reference(args.reference, s, reference_key(s))
        ref_inner = inner_maps(ref_imgs)
        drop = emitter_margin_mask(ref_imgs["shape_id"], s.scene.shape_emitter)
        with tempfile.TemporaryDirectory() as d:
            tr = Trainer(s, d)
            for it in budgets:
                tr.run(it, progress=False, log=lambda m: None)
                ci = cached_integrator(s, tr.cache)
                ci.warm_up()
                t0 = time.perf_counter()
                imgs = ci.render(args.spp, s.seed).images()
                t = time.perf_counter() - t0
                dg = i_diagnosis(inner_maps(imgs), ref_inner, imgs["rgb"], ref)
                sm = summary(dg) if dg is not None else {}
                print(f"{name:>14} {it:>5} it: train {tr.train_seconds:7.2f} s, render {t:6.2f} s, total "
                      f"{tr.train_seconds + t:7.2f} s, relMSE {rel_mse(imgs['rgb'], ref):.5f} "
                      f"(off the emitters {rel_mse_off(imgs['rgb'], ref, drop):.5f}), "
                      f"I relMSE {sm.get('i_rel_mse', float('nan')):.5f}, "
                      f"I bias {sm.get('i_mean_bias_lum', float('nan')):+.4f}, "
                      f"edge share {sm.get('edge_error_share', float('nan')):.2f}", flush=True)


if __name__ == "__main__":
    main()
