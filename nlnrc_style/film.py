"""Film: box-filtered accumulation of radiance and AOVs, deterministic in any batch split.

Samples are numbered ``flat = pixel * spp + sample``. They are summed in fixed blocks of
``block`` consecutive samples of one pixel (a divisor of spp), in sample order, and the block
sums are added to the pixel in block order. A batch always covers whole blocks, so the floating
point result does not depend on the batch size or thread count.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np

from .kernels import JIT


def block_size(spp: int, cap: int = 16) -> int:
    """Largest divisor of ``spp`` that is at most ``cap``."""
    return max(b for b in range(1, min(spp, cap) + 1) if spp % b == 0)


@nb.njit(**JIT)
def _accumulate(flat_start, block, spp, rgb, albedo, normal, depth, shape_id,
                f_rgb, f_albedo, f_normal, f_depth, f_count, f_shape):
    """Sum each block of ``block`` samples in sample order, then add it to its pixel."""
    n = rgb.shape[0]
    for b0 in range(0, n, block):
        pix = (flat_start + b0) // spp
        if (flat_start + b0) % spp == 0:
            f_shape[pix] = shape_id[b0]
        for c in range(3):
            a_r = 0.0
            a_a = 0.0
            a_n = 0.0
            for j in range(b0, b0 + block):
                a_r += rgb[j, c]
                a_a += albedo[j, c]
                a_n += normal[j, c]
            f_rgb[pix, c] += a_r
            f_albedo[pix, c] += a_a
            f_normal[pix, c] += a_n
        a_d = 0.0
        for j in range(b0, b0 + block):
            a_d += depth[j]
        f_depth[pix] += a_d
        f_count[pix] += block


@nb.njit(**JIT)
def _accumulate_scalar(flat_start, block, spp, x, f_x):
    """Block sums (in sample order) of a per-sample scalar into its pixel."""
    for b0 in range(0, x.shape[0], block):
        a = 0.0
        for j in range(b0, b0 + block):
            a += x[j]
        f_x[(flat_start + b0) // spp] += a


@dataclass
class Film:
    """Per-pixel sums (float64). ``count`` is the number of samples that reached each pixel.

    AOVs (first hit): ``albedo`` (3), ``normal`` (3, shading normal), ``depth`` (camera-space z,
    0 for misses), ``shape_id`` (of sample 0, -1 for a miss); ``extras`` are per-sample scalars
    averaged over the pixel's samples."""

    width: int
    height: int
    spp: int
    #: Names of extra per-sample scalar AOVs (summed per pixel), e.g. path-tree counters.
    extras: tuple[str, ...] = ()

    def __post_init__(self):
        P = self.width * self.height
        self.block = block_size(self.spp)
        self.rgb = np.zeros((P, 3))
        self.albedo = np.zeros((P, 3))
        self.normal = np.zeros((P, 3))
        self.depth = np.zeros(P)
        self.count = np.zeros(P, dtype=np.int64)
        self.shape_id = np.full(P, -1, dtype=np.int64)
        self.extra = {k: np.zeros(P) for k in self.extras}

    def add(self, flat_start: int, rgb, albedo, normal, depth, shape_id, extra: dict | None = None) -> None:
        """Add samples ``flat_start ..`` (whole blocks; arrays have one row per sample)."""
        n = len(rgb)
        b = self.block
        assert flat_start % b == 0 and n % b == 0, "batches must cover whole blocks"
        _accumulate(flat_start, b, self.spp, rgb, albedo, normal, depth, shape_id, self.rgb, self.albedo,
                    self.normal, self.depth, self.count, self.shape_id)
        for k in self.extras:
            _accumulate_scalar(flat_start, b, self.spp, np.ascontiguousarray(extra[k], np.float64), self.extra[k])

    def images(self) -> dict[str, np.ndarray]:
        """Averages as (H, W, c) float32 arrays: rgb, albedo, normal, depth, shape_id (int32).

        A pixel whose radiance is not finite in float32 (a NaN, or a sum beyond 3.4e38) is set to 0
        and counted in ``nonfinite_pixels``."""
        c = np.maximum(self.count, 1)[:, None]
        H, W = self.height, self.width
        rgb = self.rgb / c
        with np.errstate(over="ignore", invalid="ignore"):
            bad = ~np.all(np.isfinite(rgb.astype(np.float32)), axis=1)
        self.nonfinite_pixels = int(np.count_nonzero(bad))
        if self.nonfinite_pixels:
            rgb[bad] = 0.0
        nrm = self.normal / c
        ln = np.linalg.norm(nrm, axis=1, keepdims=True)
        nrm = np.where(ln > 0, nrm / np.where(ln > 0, ln, 1.0), 0.0)
        return {
            "rgb": rgb.reshape(H, W, 3).astype(np.float32),
            "albedo": (self.albedo / c).reshape(H, W, 3).astype(np.float32),
            "normal": nrm.reshape(H, W, 3).astype(np.float32),
            "depth": (self.depth / c[:, 0]).reshape(H, W).astype(np.float32),
            "shape_id": self.shape_id.reshape(H, W).astype(np.int32),
            **{k: (v / c[:, 0]).reshape(H, W).astype(np.float32) for k, v in self.extra.items()},
        }

    @property
    def samples_done(self) -> int:
        return int(self.count.sum())
