"""The environment map (Mitsuba's ``envmap``) in compiled per-ray functions: radiance of a
direction, the density light sampling picks it with, and the sample itself.

Conventions (Mitsuba 3's): a direction d, taken to the map's local frame (``meta`` rows 0:9,
world to local), has texture coordinates u = atan2(x, -z) / 2 pi, v = acos(y) / pi. The map
``img`` (H, W + 1, 3) holds the bitmap's rows at v = y / (H - 1) and its columns at
u = (x + 1/2) / W, with column W a copy of column 0 (periodic); radiance is the bilinear
interpolation, times ``meta[18]`` (the scale).

Sampling is piecewise constant over the (H - 1) x W cells between those samples, each cell
weighted by its corners' mean luminance (plus a small floor, so the density is positive wherever
radiance can be) times sin theta at its centre: ``cdf`` is the marginal CDF over rows (H
entries) followed by each row's CDF over columns ((H - 1) x (W + 1)). Densities are per unit solid
angle: p(d) = p_uv / (2 pi^2 sin theta) with p_uv = P(row) P(column | row) W (H - 1).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

from . import JIT

TWO_PI2 = 2.0 * math.pi * math.pi


@nb.njit(inline="always", **JIT)
def _local_uv(meta, dx, dy, dz):
    """Texture coordinates (u', v) of world direction d, u' shifted by half a texel and wrapped
    to [0, 1), and sin theta."""
    lx = meta[0] * dx + meta[1] * dy + meta[2] * dz
    ly = meta[3] * dx + meta[4] * dy + meta[5] * dz
    lz = meta[6] * dx + meta[7] * dy + meta[8] * dz
    ln = math.sqrt(lx * lx + ly * ly + lz * lz)
    if ln > 0.0:
        lx, ly, lz = lx / ln, ly / ln, lz / ln
    cy = min(1.0, max(-1.0, ly))
    return math.atan2(lx, -lz) / (2.0 * math.pi), math.acos(cy) / math.pi, math.sqrt(max(0.0, 1.0 - cy * cy))


@nb.njit(inline="always", **JIT)
def _cell(img, u, v):
    """Grid position of (u, v): (x0, y0, wx, wy) with u shifted by half a texel and wrapped."""
    h, w = img.shape[0], img.shape[1] - 1
    us = u - 0.5 / w
    us -= math.floor(us)
    X, Y = us * w, v * (h - 1)
    x0 = min(int(X), w - 1)
    y0 = min(max(int(Y), 0), h - 2)
    return x0, y0, X - x0, Y - y0


@nb.njit(inline="always", **JIT)
def env_eval(img, meta, dx, dy, dz):
    """Radiance (r, g, b) of the map along world direction d."""
    u, v, _ = _local_uv(meta, dx, dy, dz)
    x0, y0, wx, wy = _cell(img, u, v)
    s = meta[18]
    w00, w01, w10, w11 = s * (1.0 - wx) * (1.0 - wy), s * wx * (1.0 - wy), s * (1.0 - wx) * wy, s * wx * wy
    r = w00 * img[y0, x0, 0] + w01 * img[y0, x0 + 1, 0] + w10 * img[y0 + 1, x0, 0] + w11 * img[y0 + 1, x0 + 1, 0]
    g = w00 * img[y0, x0, 1] + w01 * img[y0, x0 + 1, 1] + w10 * img[y0 + 1, x0, 1] + w11 * img[y0 + 1, x0 + 1, 1]
    b = w00 * img[y0, x0, 2] + w01 * img[y0, x0 + 1, 2] + w10 * img[y0 + 1, x0, 2] + w11 * img[y0 + 1, x0 + 1, 2]
    return r, g, b


@nb.njit(inline="always", **JIT)
def env_pdf(img, cdf, meta, dx, dy, dz):
    """Solid-angle density with which :func:`env_sample` picks world direction d."""
    h, w = img.shape[0], img.shape[1] - 1
    u, v, st = _local_uv(meta, dx, dy, dz)
    if st <= 1e-12:
        return 0.0
    x0, y0, _, _ = _cell(img, u, v)
    row = cdf[y0 + 1] - cdf[y0]
    o = h + y0 * (w + 1)
    col = cdf[o + x0 + 1] - cdf[o + x0]
    return row * col * w * (h - 1) / (TWO_PI2 * st)


@nb.njit(inline="always", **JIT)
def _invert(cdf, lo, n, x):
    """Index i in [0, n) with cdf[lo + i] <= x < cdf[lo + i + 1], and x's fraction of that step."""
    a, b = 0, n - 1
    while a < b:
        mid = (a + b) // 2
        if cdf[lo + mid + 1] <= x:
            a = mid + 1
        else:
            b = mid
    step = cdf[lo + a + 1] - cdf[lo + a]
    f = (x - cdf[lo + a]) / step if step > 0.0 else 0.5
    return a, min(max(f, 0.0), 1.0 - 1e-12)


@nb.njit(inline="always", **JIT)
def env_sample(img, cdf, meta, u1, u2):
    """A world direction (dx, dy, dz) drawn from the map's sampling density, and that density."""
    h, w = img.shape[0], img.shape[1] - 1
    y0, fy = _invert(cdf, 0, h - 1, u1)
    x0, fx = _invert(cdf, h + y0 * (w + 1), w, u2)
    us, v = (x0 + fx) / w, (y0 + fy) / (h - 1)
    u = us + 0.5 / w
    theta, phi = v * math.pi, u * 2.0 * math.pi
    st = math.sin(theta)
    lx, ly, lz = st * math.sin(phi), math.cos(theta), -st * math.cos(phi)
    dx = meta[9] * lx + meta[10] * ly + meta[11] * lz
    dy = meta[12] * lx + meta[13] * ly + meta[14] * lz
    dz = meta[15] * lx + meta[16] * ly + meta[17] * lz
    ln = math.sqrt(dx * dx + dy * dy + dz * dz)
    dx, dy, dz = dx / ln, dy / ln, dz / ln
    if st <= 1e-12:
        return dx, dy, dz, 0.0
    row = cdf[y0 + 1] - cdf[y0]
    o = h + y0 * (w + 1)
    col = cdf[o + x0 + 1] - cdf[o + x0]
    return dx, dy, dz, row * col * w * (h - 1) / (TWO_PI2 * st)


@nb.njit(**JIT)
def eval_batch(img, meta, d):
    """Radiance (n, 3) along world directions d (n, 3)."""
    out = np.empty((d.shape[0], 3))
    for i in range(d.shape[0]):
        out[i, 0], out[i, 1], out[i, 2] = env_eval(img, meta, d[i, 0], d[i, 1], d[i, 2])
    return out


@nb.njit(**JIT)
def pdf_batch(img, cdf, meta, d):
    """Sampling densities (n,) of world directions d (n, 3)."""
    out = np.empty(d.shape[0])
    for i in range(d.shape[0]):
        out[i] = env_pdf(img, cdf, meta, d[i, 0], d[i, 1], d[i, 2])
    return out


@nb.njit(**JIT)
def sample_batch(img, cdf, meta, u):
    """Directions (n, 3) and their densities (n,) for uniforms u (n, 2)."""
    d = np.empty((u.shape[0], 3))
    p = np.empty(u.shape[0])
    for i in range(u.shape[0]):
        d[i, 0], d[i, 1], d[i, 2], p[i] = env_sample(img, cdf, meta, u[i, 0], u[i, 1])
    return d, p
