"""Film: box-filtered accumulation of radiance and AOVs, deterministic in any batch split.

Samples are numbered ``flat = pixel * spp + sample``. They are summed in fixed blocks of
``block`` consecutive samples of one pixel (a divisor of spp), in sample order, and the block
sums are added to the pixel in block order. A batch always covers whole blocks, so the floating
point result does not depend on the batch size or thread count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np


def block_size(spp: int, cap: int = 16) -> int:
    """Largest divisor of ``spp`` that is at most ``cap``."""
    return max(b for b in range(1, min(spp, cap) + 1) if spp % b == 0)


def _seq_block_sum(x: np.ndarray, block: int) -> np.ndarray:
    """Sum consecutive groups of ``block`` rows in a fixed, sequential order. (n*block, ...) -> (n, ...)"""
    xb = x.reshape(-1, block, *x.shape[1:])
    acc = xb[:, 0].copy()
    for j in range(1, block):
        acc += xb[:, j]
    return acc


@dataclass
class Film:
    """Per-pixel sums (float64). ``count`` is the number of samples that reached each pixel.

    AOVs (first hit): ``albedo`` (3), ``normal`` (3, shading normal), ``depth`` (camera-space z,
    0 for misses), ``shape_id`` (of sample 0, -1 for a miss)."""

    width: int
    height: int
    spp: int

    def __post_init__(self):
        P = self.width * self.height
        self.block = block_size(self.spp)
        self.rgb = np.zeros((P, 3))
        self.albedo = np.zeros((P, 3))
        self.normal = np.zeros((P, 3))
        self.depth = np.zeros(P)
        self.count = np.zeros(P, dtype=np.int64)
        self.shape_id = np.full(P, -1, dtype=np.int64)

    def add(self, flat_start: int, rgb, albedo, normal, depth, shape_id) -> None:
        """Add samples ``flat_start ..`` (whole blocks; arrays have one row per sample)."""
        n = len(rgb)
        b = self.block
        assert flat_start % b == 0 and n % b == 0, "batches must cover whole blocks"
        blocks = np.arange(flat_start // b, (flat_start + n) // b)
        pix = (blocks * b) // self.spp
        # Each pixel appears at most once per call unless the batch covers several of its blocks;
        # np.add.at applies repeated indices in order, so block order is kept.
        np.add.at(self.rgb, pix, _seq_block_sum(rgb, b))
        np.add.at(self.albedo, pix, _seq_block_sum(albedo, b))
        np.add.at(self.normal, pix, _seq_block_sum(normal, b))
        np.add.at(self.depth, pix, _seq_block_sum(depth, b))
        np.add.at(self.count, pix, b)
        first = (np.arange(flat_start, flat_start + n) % self.spp) == 0
        self.shape_id[np.arange(flat_start, flat_start + n)[first] // self.spp] = shape_id[first]

    def images(self) -> dict[str, np.ndarray]:
        """Averages as (H, W, c) float32 arrays: rgb, albedo, normal, depth, shape_id (int32)."""
        c = np.maximum(self.count, 1)[:, None]
        H, W = self.height, self.width
        nrm = self.normal / c
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0)
        return {
            "rgb": (self.rgb / c).reshape(H, W, 3).astype(np.float32),
            "albedo": (self.albedo / c).reshape(H, W, 3).astype(np.float32),
            "normal": nrm.reshape(H, W, 3).astype(np.float32),
            "depth": (self.depth / c[:, 0]).reshape(H, W).astype(np.float32),
            "shape_id": self.shape_id.reshape(H, W).astype(np.int32),
        }

    @property
    def samples_done(self) -> int:
        return int(self.count.sum())
