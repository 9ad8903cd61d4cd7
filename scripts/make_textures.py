"""Write the procedural textures of ``configs/textures/`` (made here, so they are ours to license
with the repository): ``tiles.png``, terracotta floor tiles with grout and per-tile variation,
``marble.png``, a veined stone for a plastic ball, and a hammered-metal surface of round dents
as ``hammered-heights.png`` (a bump map's heights) and ``hammered-normals.png`` (the same
surface's normal map, x -> (x + 1) / 2 in the shading frame: s along u, t along v).

    python scripts/make_textures.py
"""

from __future__ import annotations

import os

import numpy as np
from PIL import Image

OUT = os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", "configs", "textures")


def tiles(size: int = 256, n: int = 4, grout: float = 0.04) -> np.ndarray:
    rng = np.random.default_rng(11)
    y, x = (np.mgrid[0:size, 0:size] + 0.5) / size * n
    ix, iy = np.floor(x).astype(int), np.floor(y).astype(int)
    shade = rng.uniform(0.8, 1.1, size=(n, n))[iy % n, ix % n]
    base = np.array([0.72, 0.36, 0.22]) * shade[..., None]
    fx, fy = x - ix, y - iy
    edge = (np.minimum(fx, 1 - fx) < grout) | (np.minimum(fy, 1 - fy) < grout)
    img = np.where(edge[..., None], np.array([0.85, 0.83, 0.78]), base)
    return np.clip(img, 0, 1)


def marble(size: int = 256) -> np.ndarray:
    """Dark veins (where a sine of warped coordinates is near zero) on a warm white; the warp is
    smooth value noise, periodic in u so the sphere's seam does not show."""
    rng = np.random.default_rng(5)
    y, x = np.mgrid[0:size, 0:size] / size
    noise = np.zeros((size, size))
    for c in (3, 6, 12):
        g = rng.uniform(-1, 1, (c + 1, c))
        gx, gy = x * c, y * c
        i, j = np.floor(gx).astype(int), np.floor(gy).astype(int)
        tx, ty = gx - i, gy - j
        tx, ty = tx * tx * (3 - 2 * tx), ty * ty * (3 - 2 * ty)
        a, b = g[j, i % c], g[j, (i + 1) % c]
        cc, d = g[j + 1, i % c], g[j + 1, (i + 1) % c]
        noise += ((a * (1 - tx) + b * tx) * (1 - ty) + (cc * (1 - tx) + d * tx) * ty) / c ** 0.5
    v = np.abs(np.sin(2 * np.pi * (2 * x + 3 * y) + 3.0 * noise))
    vein = np.clip(1.0 - v / 0.12, 0.0, 1.0)
    img = np.array([0.93, 0.9, 0.85]) - np.array([0.6, 0.58, 0.55]) * vein[..., None]
    return np.clip(img, 0, 1)


def hammered(size: int = 256, dents: int = 90, tilt: float = 1.5) -> tuple[np.ndarray, np.ndarray]:
    """Heights (size, size) in [0, 1] of round dents scattered periodically over the unit square,
    and the normals (size, size, 3) of those heights (their uv slope times ``tilt``) encoded as
    colours."""
    rng = np.random.default_rng(4)
    y, x = np.mgrid[0:size, 0:size] / size
    h = np.zeros((size, size))
    for cx, cy in rng.random((dents, 2)):
        r = 0.04 + 0.05 * rng.random()
        for ox in (-1, 0, 1):
            for oy in (-1, 0, 1):
                d2 = ((x - cx - ox) ** 2 + (y - cy - oy) ** 2) / r ** 2
                h -= np.where(d2 < 1, (1 - d2) ** 2, 0) * r
    gu = (np.roll(h, -1, 1) - np.roll(h, 1, 1)) * size / 2  # rows run along v
    gv = (np.roll(h, -1, 0) - np.roll(h, 1, 0)) * size / 2
    n = np.stack([-tilt * gu, -tilt * gv, np.ones_like(h)], -1)
    n /= np.linalg.norm(n, axis=-1, keepdims=True)
    return (h - h.min()) / (h.max() - h.min()), (n + 1.0) / 2.0


def main() -> None:
    os.makedirs(OUT, exist_ok=True)
    heights, normals = hammered()
    for name, img in (("tiles.png", tiles()), ("marble.png", marble()), ("hammered-heights.png", heights),
                      ("hammered-normals.png", normals)):
        Image.fromarray((img * 255 + 0.5).astype(np.uint8)).save(os.path.join(OUT, name))
        print(os.path.join(OUT, name))


if __name__ == "__main__":
    main()
