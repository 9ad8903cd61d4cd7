"""Render every config in configs/ at a spp where it is clear and write the gallery PNGs.

Plain scenes are shown beside Mitsuba 3 scalar_rgb's render of the same dict at the same spp
(left ours, right Mitsuba; ``pip install mitsuba``); a Mitsuba XML scene of a folder of configs/
(``configs/<folder>/<name>.xml``, shown as ``<name>``) beside Mitsuba's render of the file as
Mitsuba's own loader reads it; run configs are shown as rendered in exact mode. Writes
``docs/gallery/<config>.png`` and prints each image's mean and timing.

    python scripts/gallery.py [--spp 256] [--only glass dof] [--out docs/gallery]
"""

from __future__ import annotations

import argparse
import os
import sys
import tempfile
import time

import numpy as np
from PIL import Image, ImageDraw

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, REPO)
sys.path.insert(0, os.path.join(REPO, "tests"))

from nlnrc_style.outputs import read_exr  # noqa: E402
from nlnrc_style.run_config import is_run_config  # noqa: E402
from nlnrc_style.scene.loader import read_config_file  # noqa: E402
from training.cli import main as cli  # noqa: E402


def srgb8(rgb: np.ndarray) -> np.ndarray:
    x = np.clip(rgb, 0.0, 1.0)
    x = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1 / 2.4) - 0.055)
    return (x * 255 + 0.5).astype(np.uint8)


def label(img: np.ndarray, text: str) -> Image.Image:
    im = Image.fromarray(img)
    ImageDraw.Draw(im).text((3, 2), text, fill=(255, 255, 0))
    return im


def render_ours(path: str, spp: int, tmp: str) -> np.ndarray:
    out = os.path.join(tmp, os.path.splitext(os.path.basename(path))[0] + ".exr")
    args = ["render", path, "--out", out, "--no-progress"] + (["--spp", str(spp)] if spp else [])
    if cli(args) != 0:
        raise SystemExit(f"render of {path} failed")
    ch, _ = read_exr(out)
    return np.stack([ch["R"], ch["G"], ch["B"]], -1)


def render_mitsuba(path: str, spp: int) -> np.ndarray | None:
    try:
        import mitsuba_ref
    except ImportError:
        return None
    mi = mitsuba_ref.mitsuba()
    if path.endswith(".xml"):
        return np.array(mi.render(mi.load_file(path), spp=spp))
    d = mitsuba_ref.to_mitsuba(read_config_file(path), os.path.dirname(os.path.abspath(path)))
    return np.array(mi.render(mi.load_dict(d), spp=spp))


def configs() -> list[tuple[str, str]]:
    """(name, path) of every config: configs/*.yaml and configs/<folder>/*.xml."""
    root = os.path.join(REPO, "configs")
    out = [(f[:-5], os.path.join(root, f)) for f in os.listdir(root) if f.endswith(".yaml")]
    for d in os.listdir(root):
        if os.path.isdir(os.path.join(root, d)):
            out += [(f[:-4], os.path.join(root, d, f)) for f in os.listdir(os.path.join(root, d)) if f.endswith(".xml")
                    and f != "room_walls.xml"]  # an include, not a scene
    return sorted(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=256, help="spp of plain scenes (run configs keep theirs)")
    ap.add_argument("--only", nargs="*", default=None)
    ap.add_argument("--out", default=os.path.join(REPO, "docs", "gallery"))
    a = ap.parse_args(argv)
    os.makedirs(a.out, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        for name, path in configs():
            if a.only and name not in a.only:
                continue
            run = not path.endswith(".xml") and is_run_config(read_config_file(path))
            t0 = time.perf_counter()
            ours = render_ours(path, 0 if run else a.spp, tmp)
            t1 = time.perf_counter()
            panels = [label(srgb8(ours), f"{name} (ours{', exact' if run else ''})")]
            msg = f"{name}: ours mean {np.round(ours.reshape(-1, 3).mean(0), 4)} in {t1 - t0:.1f} s"
            if not run:
                ref = render_mitsuba(path, a.spp)
                if ref is not None:
                    panels.append(label(srgb8(ref), "Mitsuba 3"))
                    t2 = time.perf_counter() - t1
                    msg += f"; Mitsuba mean {np.round(ref.reshape(-1, 3).mean(0), 4)} in {t2:.1f} s"
            w, h = panels[0].size
            sheet = Image.new("RGB", (w * len(panels), h))
            for i, p in enumerate(panels):
                sheet.paste(p, (i * w, 0))
            scale = max(1, 320 // h)
            sheet.resize((sheet.width * scale, h * scale), Image.NEAREST).save(os.path.join(a.out, name + ".png"))
            print(msg, flush=True)


if __name__ == "__main__":
    main()
