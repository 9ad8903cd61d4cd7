"""Spectra given as wavelength:value pairs, converted to linear sRGB the way Mitsuba 3's RGB
variants convert them when they load a scene.

The piecewise-linear spectrum is integrated against the CIE 1931 2-degree colour matching
functions at 1000 evenly spaced wavelengths from 360 to 830 nm (those outside the spectrum's own
range add nothing), weighted by the CIE D65 illuminant except inside an emitter, normalised by
the integral of y-bar, and taken from XYZ to linear sRGB (Rec. 709 primaries, D65 white).
Reflectance-like values are then clamped to [0, 1], others to >= 0. The tables (1 nm, 360-830 nm)
are in ``data/cie1931_d65.npz`` (written by ``scripts/make_cie_tables.py``).
"""

from __future__ import annotations

import functools
import os

import numpy as np

#: XYZ -> linear sRGB (Rec. 709 primaries, D65 white point).
XYZ_TO_SRGB = np.array([[3.240479, -1.537150, -0.498535],
                        [-0.969256, 1.875991, 0.041556],
                        [0.055648, -0.204043, 1.057311]])
LAMBDA_MIN, LAMBDA_MAX, STEPS = 360.0, 830.0, 1000
_TABLES = os.path.join(os.path.dirname(os.path.abspath(__file__)), "data", "cie1931_d65.npz")


@functools.lru_cache(maxsize=1)
def _grid():
    """The integration wavelengths (1000,), the colour matching functions (1000, 3) and D65
    (1000,) there, and the y-bar normalisation."""
    t = np.load(_TABLES)
    w = LAMBDA_MIN + np.arange(STEPS) / (STEPS - 1) * (LAMBDA_MAX - LAMBDA_MIN)
    xyz = np.stack([np.interp(w, t["wavelength"], t["xyz"][:, c]) for c in range(3)], axis=1)
    return w, xyz, np.interp(w, t["wavelength"], t["d65"]), float(t["y_normalization"])


def spectrum_to_rgb(wavelengths, values, d65: bool = True, bounded: bool = True) -> tuple[np.ndarray, bool]:
    """Linear sRGB (3,) of the spectrum through (wavelengths (k,) nm, increasing; values (k,)),
    with the D65 weight (``d65``, reflectances) or without (emitted radiance), clamped to [0, 1]
    (``bounded``) or to >= 0; and whether it was clamped (out of gamut)."""
    lam = np.asarray(wavelengths, np.float64)
    val = np.asarray(values, np.float64)
    if lam.ndim != 1 or lam.shape != val.shape or len(lam) < 2 or np.any(np.diff(lam) <= 0):
        raise ValueError("a spectrum needs at least two wavelength:value pairs with increasing wavelengths")
    w, cmf, ill, norm = _grid()
    keep = (w >= lam[0]) & (w <= lam[-1])
    v = np.interp(w[keep], lam, val) * (ill[keep] if d65 else 1.0)
    xyz = (cmf[keep] * v[:, None]).sum(axis=0) * ((LAMBDA_MAX - LAMBDA_MIN) / STEPS) * norm
    rgb = XYZ_TO_SRGB @ xyz
    out = np.clip(rgb, 0.0, 1.0) if bounded else np.maximum(rgb, 0.0)
    return out, bool(np.any(out != rgb))
