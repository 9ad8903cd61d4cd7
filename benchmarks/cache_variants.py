"""Train cache variants of one run config and score their cached renders against a reference.

    python benchmarks/cache_variants.py CONFIG REFERENCE.exr --budgets 50,100,200 \
        --variant base= --variant lambda1=training.td_lambda=1 ...

Each variant is a name and ``--set``-style overrides (``key=value`` separated by ``;``). For each
variant the cache trains up to each budget (iterations, accumulated), renders cached at
``--spp`` and prints: training seconds, render seconds, relMSE of the styled image and of the
cached I (against the reference EXR's ``inner_I_*`` channels, when it has them). The reference
is an exact render written by ``nlnrc-style compare`` (``reference.exr`` of its run folder).
With ``--seeds 0,1,...`` each variant trains once per seed (``cache.seed`` and ``training.seed``)
and a mean line per budget follows: one training run's error swings by 10-20 % with the seed,
more than many of the variants differ by. With two seeds or more a line splits the cached I's
relative error off the emitters into what the caches share (its mean: a bias; the rms of the
rest: structure every seed learns alike, with the reference's own noise in I and the pixels
whose samples straddle two surfaces) and what each cache has of its own (training noise).
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
import yaml

sys.path.insert(0, os.path.join(os.path.dirname(os.path.abspath(__file__)), ".."))

from nlnrc_style.render import RenderOptions  # noqa: E402
from training.cached import cached_integrator  # noqa: E402
from training.compare import (  # noqa: E402
    emitter_margin_mask,
    read_references,
    reference_key,
    rel_mse,
    rel_mse_off,
)
from training.diagnostics import LUM, i_diagnosis, inner_maps, summary  # noqa: E402
from training.session import open_session  # noqa: E402
from training.trainer import Trainer  # noqa: E402

_said = []  # the reference's own error printed once


def _overrides(spec: str) -> dict:
    out = {}
    for kv in filter(None, spec.split(";")):
        k, v = kv.split("=", 1)
        out[k.strip()] = yaml.safe_load(v)
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("config")
    ap.add_argument("reference", help="a reference EXR of compare, or several (different seeds) joined by commas: "
                    "averaged, and their own relMSE printed")
    ap.add_argument("--budgets", default="50,100,200")
    ap.add_argument("--spp", type=int, default=16)
    ap.add_argument("--variant", action="append", default=[], help="name=key=value;key=value")
    ap.add_argument("--seeds", default=None, help="comma-separated seeds (default: the config's)")
    args = ap.parse_args()
    budgets = [int(b) for b in args.budgets.split(",")]
    seeds = [None] if args.seeds is None else [int(x) for x in args.seeds.split(",")]
    for var in args.variant or ["base="]:
        name, _, spec = var.partition("=")
        rows = [run_variant(args, name, spec, budgets, seed) for seed in seeds]
        if len(rows) > 1:
            for k, it in enumerate(budgets):
                mean = {key: sum(r[k][key] for r in rows) / len(rows) for key in rows[0][k] if not key.startswith("_")}
                print(f"{name:>14} {it:>5} it: mean of {len(rows)} seeds: total {mean['total']:7.2f} s, relMSE "
                      f"{mean['rel']:.5f} (off the emitters {mean['off']:.5f}), I relMSE {mean['i_rel']:.5f}, "
                      f"I bias {mean['i_bias']:+.4f}", flush=True)
                split = seed_split([r[k] for r in rows])
                if split is not None:
                    print(f"{name:>14} {it:>5} it: cached I error, relative, on the pixels off the emitters: mean "
                          f"{split[0]:+.2%}, the rest of what the seeds share {split[1]:.2%} rms, each cache's own "
                          f"{split[2]:.2%} rms", flush=True)


def seed_split(rows: list[dict]) -> tuple[float, float, float] | None:
    """The cached I's relative luminance error maps of caches trained with different seeds
    (``_e`` (H, W) each, on the pixels ``_m``) split into what they share (its mean, and the rms
    of the rest) and what each has of its own (rms, the seeds' sample spread); None without I
    channels."""
    if any(r.get("_e") is None for r in rows):
        return None
    m = np.logical_and.reduce([r["_m"] for r in rows])
    e = np.stack([r["_e"][m] for r in rows])
    n = len(rows)
    own = e.var(axis=0, ddof=1).mean()
    shared = e.mean(axis=0)
    rest = max(float(((shared - shared.mean()) ** 2).mean() - own / n), 0.0)
    return float(shared.mean()), rest**0.5, float(own) ** 0.5


def run_variant(args, name, spec, budgets, seed):
    """Train one variant (overrides ``spec``) with ``seed`` (None: the config's) up to each budget
    and print a line per budget; returns the figures per budget."""
    over = _overrides(spec)
    if seed is not None:
        over.update({"cache.seed": seed, "training.seed": seed})
        name = f"{name}/s{seed}"
    out = []
    s = open_session(args.config, RenderOptions(overrides=over), "compare")
    s.run.run_prepass()
    refs = args.reference.split(",")
    ref, ref_imgs, ref_info = read_references(refs if len(refs) > 1 else refs[0], s, reference_key(s))
    ref_inner = inner_maps(ref_imgs)
    drop = emitter_margin_mask(ref_imgs["shape_id"], s.scene.shape_emitter)
    if "own_rel_mse" in ref_info and not _said:
        print(f"reference: the mean of {len(refs)}; its own relMSE {ref_info['own_rel_mse']:.5f}, off the emitters "
              f"{ref_info['own_rel_mse_off_emitters']:.5f} (in every error below)")
        _said.append(True)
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
            row = {"total": tr.train_seconds + t, "rel": rel_mse(imgs["rgb"], ref),
                   "off": rel_mse_off(imgs["rgb"], ref, drop), "i_rel": sm.get("i_rel_mse", float("nan")),
                   "i_bias": sm.get("i_mean_bias_lum", float("nan")), "_e": None}
            if dg is not None:
                lum = ref_inner["I"] @ LUM
                row["_m"] = dg["mask"] & ~drop & (lum > 1e-3)
                row["_e"] = (dg["bias"] @ LUM) / np.maximum(lum, 1e-3)
            out.append(row)
            print(f"{name:>14} {it:>5} it: train {tr.train_seconds:7.2f} s, render {t:6.2f} s, total "
                  f"{row['total']:7.2f} s, relMSE {row['rel']:.5f} (off the emitters {row['off']:.5f}), "
                  f"I relMSE {row['i_rel']:.5f}, I bias {row['i_bias']:+.4f}, "
                  f"edge share {sm.get('edge_error_share', float('nan')):.2f}", flush=True)
    return out


if __name__ == "__main__":
    main()
