"""Textured against untextured Cornell box: the cost of texture lookups inside the kernels.

Renders the built-in Cornell box (256x256, 64 spp, max_depth 8) as it is, with its back wall
textured (a 1024x1024 8-bit bitmap, bilinear, on the wall's reflectance: the target, textured at
>= 0.9x the untextured speed), and, as a harder case, with the back wall, floor and ceiling
textured and the texture tiled 4 x 4 by ``to_uv`` (most hits textured, each pixel spanning ~16
texels, so lookups miss the caches), and with the back wall's textured diffuse under a normal
map (a second bitmap lookup and the perturbed frame at every hit), alternating the four; prints
the best time of each and the speed ratios.

    python benchmarks/bench_textures.py [--spp 64] [--size 256] [--repeat 5]
"""

from __future__ import annotations

import argparse
import copy
import os
import sys
import tempfile
import time

import numpy as np
from PIL import Image

from nlnrc_style import tracing
from nlnrc_style.integrators import PathTracer, RenderStats
from nlnrc_style.render import BUILTIN_DIR
from nlnrc_style.scene.loader import load_scene_dict, read_config_file


def texture_file(folder: str, size: int = 1024) -> str:
    """A size x size PNG of coloured value noise (smooth at several scales, so bilinear lookups
    touch a realistic spread of texels)."""
    rng = np.random.default_rng(0)
    img = np.zeros((size, size, 3))
    for cells in (4, 16, 64, 256):
        g = rng.uniform(0, 1, size=(cells, cells, 3))
        img += np.kron(g, np.ones((size // cells, size // cells, 1))) / 4
    path = os.path.join(folder, "noise.png")
    Image.fromarray((img * 255).astype(np.uint8)).save(path)
    return path


def textured(d: dict, tex_path: str, walls=("back",), tiles: int = 1) -> dict:
    """The Cornell box with the white reflectance of ``walls`` textured, ``tiles`` x ``tiles``."""
    d = copy.deepcopy(d)
    d["white_tex"] = {"type": "diffuse", "reflectance": {"type": "bitmap", "filename": tex_path,
                                                         "to_uv": {"scale": [tiles, tiles, 1]}}}
    for k in walls:
        d[k]["bsdf"] = {"type": "ref", "id": "white_tex"}
    return d


def normal_mapped(d: dict, tex_path: str) -> dict:
    """The Cornell box with its back wall textured and under a normal map (the same bitmap, raw)."""
    d = textured(d, tex_path)
    d["white_tex"] = {"type": "normalmap", "bsdf": d["white_tex"],
                      "normalmap": {"type": "bitmap", "filename": tex_path, "raw": True}}
    return d


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--repeat", type=int, default=5, help="runs per scene; the best time counts")
    args = ap.parse_args(argv)

    d = read_config_file(os.path.join(BUILTIN_DIR, "cornell-box.yaml"))
    d["sensor"]["film"]["width"] = d["sensor"]["film"]["height"] = args.size
    d["integrator"]["max_depth"] = 8
    with tempfile.TemporaryDirectory() as tmp:
        tex = texture_file(tmp)
        scenes = {"untextured": load_scene_dict(d), "back wall": load_scene_dict(textured(d, tex)),
                  "3 walls, 4x4 tiles": load_scene_dict(textured(d, tex, ("back", "floor", "ceiling"), 4)),
                  "back wall, normal-mapped": load_scene_dict(normal_mapped(d, tex))}
    tracers = {k: PathTracer(s, tracing.EmbreeTracer(s)) for k, s in scenes.items()}
    for pt in tracers.values():
        pt.render(1, 1)  # compile kernels / warm caches outside the timing
    best = {k: np.inf for k in scenes}
    runs = {k: [] for k in scenes}
    means, rays = {}, {}
    for _ in range(args.repeat):
        for k, pt in tracers.items():
            stats = RenderStats()
            t0 = time.perf_counter()
            img = pt.render(args.spp, 0, stats=stats).images()["rgb"]
            t = time.perf_counter() - t0
            runs[k].append(t)
            best[k] = min(best[k], t)
            means[k] = img.reshape(-1, 3).mean(0)
            rays[k] = sum(stats.rays.values())
    n = args.size * args.size * args.spp
    for k in scenes:
        m = means[k]
        print(f"{k}: {args.size}x{args.size}, {args.spp} spp: best {best[k]:.2f} s ({n / best[k] / 1e6:.3f} M "
              f"samples/s, {rays[k] / best[k] / 1e6:.2f} M rays/s), runs " + ", ".join(f"{t:.2f}" for t in runs[k])
              + f"; image mean {m[0]:.4f} {m[1]:.4f} {m[2]:.4f}")
    # Darker textures end paths sooner (Russian roulette), so rays/s is the fairer speed too.
    for k in list(scenes)[1:]:
        pairs = [u / t for u, t in zip(runs["untextured"], runs[k], strict=True)]
        target = " (target >= 0.90)" if k == "back wall" else ""
        ray_ratio = (rays[k] / best[k]) / (rays["untextured"] / best["untextured"])
        print(f"{k}: textured / untextured speed = {best['untextured'] / best[k]:.2f} in samples/s, "
              f"{ray_ratio:.2f} in rays/s (best of each){target}; samples/s per run "
              + ", ".join(f"{q:.2f}" for q in pairs) + f" (median {np.median(pairs):.2f})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
