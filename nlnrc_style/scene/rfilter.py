"""Reconstruction filters (``rfilter``): Mitsuba's ``gaussian`` (its default), ``tent`` and ``box``.

Mitsuba splats every sample into the pixels its filter covers and divides each pixel by its sum
of filter weights; a pixel then converges to the filter-weighted mean of the radiance around its
centre, sum_x f(x - c) L(x) / sum_x f(x - c), with f separable, f(dx, dy) = f1(dx) f1(dy). This
renderer samples the same weighting instead (filter importance sampling, as pbrt-v4 does for
positive filters): a sample of pixel c is placed at c + (dx, dy) with dx, dy drawn from the
density f1 / integral(f1), and pixels keep an unweighted mean. Both converge to the same image;
each sample stays in one pixel, so per-pixel estimates (the path tree's roots, line and tone
frames, Ray tiles) are unchanged. Mitsuba splats only samples on the film, so near the border a
pixel's filter is cut to the film; the sampled profile is cut the same way (the uniform is mapped
into the CDF's range over the film).

1-D profiles, x in pixels (Mitsuba's; it splats with them discretised into ``RESOLUTION`` steps
over the radius, each the profile's value at the step's inner end, and so does the sampling here):

* ``gaussian``: max(0, exp(-x^2 / (2 stddev^2)) - exp(-8)) on |x| <= radius = 4 stddev
  (stddev 0.5 by default: radius 2);
* ``tent``: max(0, 1 - |x| / radius) (radius 1 by default);
* ``box``: 1 on |x| <= 1/2 (the pixel itself).

The kernels draw the offset from :attr:`ReconstructionFilter.table`, the inverse of the
profile's CDF at ``TABLE_SIZE`` evenly spaced probabilities, linearly interpolated (an empty
table is the pixel box: the uniform is the offset from the pixel's corner).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from ..errors import ConfigError
from .params import ParamSpec, parse_params

#: Entries of an inverse-CDF table: each of its intervals holds 1 / (TABLE_SIZE - 1) of the
#: probability, spread uniformly over the interval.
TABLE_SIZE = 4097
#: Steps of Mitsuba's discretised filter (MI_FILTER_RESOLUTION): its splatting weighs a sample by
#: the profile at the inner end of the step its distance falls in.
RESOLUTION = 31
#: Filters with a sampled profile, and their parameters (Mitsuba's defaults).
FILTER_SPECS = {
    "gaussian": {"stddev": ParamSpec("float", 0.5, lo=0.0, hi=64.0, lo_open=True, doc="pixels")},
    "tent": {"radius": ParamSpec("float", 1.0, lo=0.0, hi=64.0, lo_open=True, doc="pixels")},
    "box": {},  # Mitsuba's box has no parameter: radius 1/2
}
#: Mitsuba's filters with negative lobes: rendered with the default gaussian (and a warning).
SIGNED_FILTERS = ("mitchell", "catmullrom", "lanczos")


@dataclass(frozen=True)
class ReconstructionFilter:
    """A separable, non-negative pixel filter. ``name`` : gaussian | tent | box ; ``radius`` :
    support half-width in pixels ; ``stddev`` : the gaussian's (pixels, else 0)."""

    name: str = "gaussian"
    radius: float = 2.0
    stddev: float = 0.5
    table: np.ndarray = field(init=False, repr=False, compare=False)

    def __post_init__(self):
        object.__setattr__(self, "table", self._inverse_cdf())

    @property
    def is_pixel_box(self) -> bool:
        """True for the box of radius 1/2: a sample's film point is uniform in its pixel."""
        return self.name == "box" and self.radius == 0.5

    def profile(self, x: np.ndarray) -> np.ndarray:
        """The continuous 1-D profile at offsets ``x`` (pixels), as Mitsuba's ``eval``."""
        x = np.abs(np.asarray(x, np.float64))
        r = self.radius
        if self.name == "gaussian":
            a = -1.0 / (2.0 * self.stddev ** 2)
            return np.where(x <= r, np.maximum(0.0, np.exp(a * x * x) - np.exp(a * r * r)), 0.0)
        if self.name == "tent":
            return np.maximum(0.0, 1.0 - x / r)
        return (x <= r).astype(np.float64)

    def eval(self, x: np.ndarray) -> np.ndarray:
        """The weight Mitsuba splats with at offsets ``x`` (pixels), its ``eval_discretized``:
        the profile at the inner end of each of RESOLUTION steps over [0, radius), 0 beyond."""
        x = np.abs(np.asarray(x, np.float64))
        i = np.minimum((x * (RESOLUTION / self.radius)).astype(np.int64), RESOLUTION)
        return np.append(self.profile(self.radius * np.arange(RESOLUTION) / RESOLUTION), 0.0)[i]

    def _inverse_cdf(self) -> np.ndarray:
        """(TABLE_SIZE,) offsets x_i with CDF(x_i) = i / (TABLE_SIZE - 1) of the density
        :meth:`eval` / its integral, or (0,) for the pixel box. The density is constant on each
        step, so the CDF at the steps' edges is exact and linear between them."""
        if self.is_pixel_box:
            return np.zeros(0)
        r, n = self.radius, RESOLUTION
        v = self.profile(r * np.arange(n) / n)
        edges = r * np.arange(-n, n + 1) / n
        dens = np.concatenate([v[::-1], v])  # steps from -radius to radius
        cdf = np.concatenate([[0.0], np.cumsum(dens * (r / n))])
        cdf /= cdf[-1]
        # Where the CDF is flat (a zero density) keep the first x: np.interp needs increasing xp.
        keep = np.concatenate([[True], np.diff(cdf) > 0.0])
        out = np.interp(np.linspace(0.0, 1.0, TABLE_SIZE), cdf[keep], edges[keep])
        out[0], out[-1] = -r, r
        return out

    def cdf(self, x: np.ndarray) -> np.ndarray:
        """The probability of an offset below x (pixels from the centre), read off the table."""
        x = np.asarray(x, np.float64)
        if not len(self.table):
            return np.clip(x + 0.5, 0.0, 1.0)
        n = len(self.table)
        i = np.clip(np.searchsorted(self.table, x, side="right") - 1, 0, n - 2)
        lo, hi = self.table[i], self.table[i + 1]
        return np.clip((i + np.clip((x - lo) / (hi - lo), 0.0, 1.0)) / (n - 1), 0.0, 1.0)

    def jitter(self, u: np.ndarray, cell=None, size: int | None = None) -> np.ndarray:
        """Film offsets (pixels from the pixel's corner) for uniforms ``u`` (n,): the numpy twin
        of the kernels' ``film_jitter``. With ``cell`` (n,) and ``size``, the pixel's number along
        the axis and the film's size, the filter is cut to the film (as Mitsuba's splatting,
        which only sees samples on the film); without, it is not."""
        u = np.asarray(u, np.float64)
        if not len(self.table):
            return u
        if cell is not None:
            cell = np.asarray(cell, np.float64)
            a = self.cdf(-0.5 - cell)
            u = a + u * (self.cdf(size - 0.5 - cell) - a)
        n = len(self.table)
        t = u * (n - 1)
        i = np.minimum(t.astype(np.int64), n - 2)
        return 0.5 + self.table[i] + (self.table[i + 1] - self.table[i]) * (t - i)


def parse_rfilter(d: dict, key: str, warnings: list[str]) -> ReconstructionFilter:
    """The filter of a film's ``rfilter`` dict (its ``type`` and parameters); a filter with
    negative lobes becomes the default gaussian, with a warning."""
    t = d["type"]
    if t in SIGNED_FILTERS:
        warnings.append(f"{key}: {t!r} has negative lobes; it is rendered with the gaussian filter (stddev 0.5)")
        return ReconstructionFilter()
    if t not in FILTER_SPECS:
        raise ConfigError(f"unknown reconstruction filter {t!r} (allowed: {', '.join(FILTER_SPECS)}, "
                          f"{', '.join(SIGNED_FILTERS)})", key + ".type")
    vals = parse_params(FILTER_SPECS[t], {k: v for k, v in d.items() if k != "type"}, key, t)
    if t == "gaussian":
        return ReconstructionFilter("gaussian", 4.0 * vals["stddev"], vals["stddev"])
    return ReconstructionFilter(t, vals.get("radius", 0.5), 0.0)
