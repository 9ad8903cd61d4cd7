"""The two studies of the tone supplemental, as tables and a plot.

* **Extrapolation (S2 Fig. 2).** A spherical mirror reflecting a wall; anchors are traced from
  the left half of the film only, so a vertex seen in the right half must be extrapolated
  further the further right it is. Vertices of mirror paths from known film positions are
  inverted by every fit method (closed form off) and the error against the known position is
  tabulated against the extrapolation distance (pixels right of the anchor region's edge;
  negative = inside it).
* **Roughness (S2 Fig. 5).** ``configs/tone-ggx-sweep.yaml`` rendered in exact mode; over the
  pixels of each sphere, the fractions of samples whose first lifted vertex (the hatched floor
  seen in the sphere) was inverted in closed form, by MLS or by a fallback, and how many MLS
  fits extrapolated, against the sphere's GGX roughness.

    python benchmarks/bench_tone_studies.py [--spp 8] [--plot docs/tone_studies.png]
"""

from __future__ import annotations

import argparse
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.join(HERE, "..", "tests"))

from nlnrc_style.render import RenderOptions  # noqa: E402
from nlnrc_style.resolved_run import resolve_run  # noqa: E402
from nlnrc_style.scene.loader import load_scene_dict  # noqa: E402
from nlnrc_style.tone.anchors import build_anchors  # noqa: E402
from nlnrc_style.tone.lift import Lifter  # noqa: E402
from nlnrc_style.tone.params import FIT_METHODS, ToneConfig  # noqa: E402
from nlnrc_style.tracing import EmbreeTracer  # noqa: E402

BINS = [-40, -10, 0, 5, 10, 20, 50]


def extrapolation_study(n: int = 4000):
    from test_tone_lift import SPHERE, W, lift_at, scene_with

    sc = load_scene_dict(scene_with(SPHERE))
    tr = EmbreeTracer(sc)
    base = dict(closed_form=False, reference_width=W, search_radius=W, anchor_region=(0.0, 0.0, 0.5, 1.0))
    anchors = build_anchors(sc, tr, ToneConfig(**base))
    rng = np.random.default_rng(7)
    s_true = np.stack([rng.uniform(40, 130, n), rng.uniform(20, 100, n)], axis=1)
    rows = {}
    for m in FIT_METHODS:
        s, used, ext, ok = lift_at(Lifter(sc, anchors, ToneConfig(**base, method=m)), sc, tr, s_true, s_true)
        dist = s_true[ok, 0] - W / 2
        err = np.linalg.norm(s - s_true[ok], axis=1)
        rows[m] = [(float(np.median(err[(dist >= a) & (dist < b)])) if np.any((dist >= a) & (dist < b)) else np.nan)
                   for a, b in zip(BINS[:-1], BINS[1:], strict=True)]
    print("Extrapolation study (spherical mirror, anchors from x < W/2; median error in px by distance past the edge)")
    print(f"{'method':14s}" + "".join(f"{f'[{a},{b})':>10s}" for a, b in zip(BINS[:-1], BINS[1:], strict=True)))
    for m, r in rows.items():
        print(f"{m:14s}" + "".join(f"{v:10.3f}" for v in r))
    return rows


def roughness_study(spp: int):
    path = os.path.join(HERE, "..", "configs", "tone-ggx-sweep.yaml")
    run = resolve_run(path, RenderOptions(spp=spp, progress=False), "render")
    run.run_prepass()
    from nlnrc_style.integrators import PathTreeIntegrator, RenderStats

    it = PathTreeIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact)
    img = it.render(spp, run.seed, stats=RenderStats()).images()
    names = [s.name for s in run.scene.shapes]
    out = []
    print(f"\nRoughness study ({os.path.basename(path)}, {spp} spp): fractions of each sphere's samples whose first "
          "lifted vertex was inverted by")
    print(f"{'sphere':8s}{'alpha':>7s}{'closed':>9s}{'mls':>9s}{'fallback':>10s}{'extrap.':>9s}")
    for k in range(5):
        sh = names.index(f"s{k}")
        px = img["shape_id"] == sh
        mat = run.scene.shape_material[sh]
        alpha = float(run.scene.mat_roughness[mat])
        row = [float(img[c][px].mean()) for c in ("tone_closed_form", "tone_mls", "tone_fallback",
                                                  "tone_extrapolated")]
        out.append((alpha, *row))
        print(f"{'s' + str(k):8s}{alpha:7.2f}" + "".join(f"{v:9.3f}" for v in row))
    return out


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=8)
    ap.add_argument("--plot", default=None, help="write both studies as a PNG")
    args = ap.parse_args(argv)
    ext = extrapolation_study()
    rough = roughness_study(args.spp)
    if args.plot:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, (a1, a2) = plt.subplots(1, 2, figsize=(10, 3.6))
        mid = [(a + b) / 2 for a, b in zip(BINS[:-1], BINS[1:], strict=True)]
        for m, r in ext.items():
            a1.plot(mid, r, marker="o", label=m)
        a1.set_yscale("log")
        a1.set_xlabel("extrapolation distance (px past the anchor edge)")
        a1.set_ylabel("median inversion error (px)")
        a1.axvline(0, color="grey", lw=0.5)
        a1.legend(fontsize=7)
        r = np.array(rough)
        for j, lab in enumerate(("closed form", "MLS", "fallback", "extrapolated"), start=1):
            a2.plot(r[:, 0], r[:, j], marker="o", label=lab)
        a2.set_xlabel("GGX roughness alpha")
        a2.set_ylabel("fraction of samples")
        a2.legend(fontsize=7)
        fig.tight_layout()
        fig.savefig(args.plot, dpi=110)
        print(f"wrote {args.plot}")


if __name__ == "__main__":
    main()
