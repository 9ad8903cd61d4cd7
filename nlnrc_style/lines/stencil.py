"""Line stencils, auxiliary image-space offsets and line sample counts (supplemental S1.4, S1.5).

Offsets are image-space displacements from a base pixel in *pixels* (float64, last axis (x, y)).
All auxiliary offsets of a base path are drawn in one disk whose radius is the largest
``bounding_radius`` of the active line types; each line type then keeps the offsets its own
stencil ``contains`` (the "bounding disk" strategy of S1.4).

The gradient-search line estimator only needs the stencil region to be symmetric under
``o -> -o``; the stencils here are radially symmetric (disk, radial profile) or have the square's
four-fold symmetry.
"""

from __future__ import annotations

import math

import numpy as np


def _positive(owner: str, name: str, value) -> float:
    """``value`` as a float if it is a finite number > 0, else ValueError naming the parameter."""
    try:
        x = float(value)
    except (TypeError, ValueError):
        raise ValueError(f"{owner} {name} must be a finite number > 0, got {value!r}") from None
    if not (math.isfinite(x) and x > 0.0):
        raise ValueError(f"{owner} {name} must be a finite number > 0, got {value!r}")
    return x


def strata_grid(n_aux: int) -> tuple[int, int]:
    """``(rows, cols)`` with ``rows * cols == n_aux`` and ``rows <= cols`` as close as possible (prime: 1 x n)."""
    rows = max(r for r in range(1, math.isqrt(n_aux) + 1) if n_aux % r == 0)
    return rows, n_aux // rows


def concentric_disk(x: np.ndarray, y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shirley-Chiu concentric map of the unit square onto the unit disk (area preserving).

    x, y : (...) in [0, 1]. Returns the disk point (px, py), each (...), with px^2 + py^2 <= 1.
    Square rings ``max(|a|, |b|) = r`` (a = 2x - 1, b = 2y - 1) go to circles of radius r, and the
    position along a ring to the angle, so equal areas of the square map to equal areas of the disk.
    """
    a, b = 2.0 * x - 1.0, 2.0 * y - 1.0
    horiz = np.abs(a) > np.abs(b)
    r = np.where(horiz, a, b)
    safe_a = np.where(a == 0.0, 1.0, a)
    safe_b = np.where(b == 0.0, 1.0, b)
    phi = np.where(horiz, (np.pi / 4.0) * (b / safe_a), np.pi / 2.0 - (np.pi / 4.0) * (a / safe_b))
    phi = np.where((a == 0.0) & (b == 0.0), 0.0, phi)
    return r * np.cos(phi), r * np.sin(phi)


def stratified_disk(u1: np.ndarray, u2: np.ndarray, n_aux: int, radius: float) -> np.ndarray:
    """Stratified auxiliary offsets in the disk of ``radius`` pixels around each base pixel.

    u1, u2 : (m, n_aux) uniforms in [0, 1), one pair per auxiliary sample.
    n_aux : number of auxiliary samples per path (>= 1). The unit square is cut into a grid of
        ``rows x cols = n_aux`` cells, as square as possible (``rows`` the largest divisor of
        ``n_aux`` not above its square root; 1 x n_aux when n_aux is prime). Sample j lies in cell
        ``(row, col) = divmod(j, cols)`` at ``((col + u1) / cols, (row + u2) / rows)`` and is mapped
        by ``concentric_disk``; the map preserves area, so the strata stay of equal area in the disk.
    radius : disk radius in pixels (> 0).
    Returns offsets (m, n_aux, 2) in pixels, each with norm <= radius.
    """
    radius = _positive("stratified_disk", "radius", radius)
    if isinstance(n_aux, bool) or not isinstance(n_aux, (int, np.integer)) or n_aux < 1:
        raise ValueError(f"stratified_disk n_aux must be an integer >= 1, got {n_aux!r}")
    u1 = np.asarray(u1, dtype=np.float64)
    u2 = np.asarray(u2, dtype=np.float64)
    if u1.ndim != 2 or u1.shape[1] != n_aux or u2.shape != u1.shape:
        raise ValueError(f"stratified_disk u1, u2 must have shape (m, {n_aux}), got {u1.shape} and {u2.shape}")
    if not (np.all((u1 >= 0.0) & (u1 < 1.0)) and np.all((u2 >= 0.0) & (u2 < 1.0))):
        raise ValueError("stratified_disk u1, u2 must lie in [0, 1), got values outside (or NaN)")
    rows, cols = strata_grid(int(n_aux))
    row, col = np.divmod(np.arange(n_aux), cols)
    px, py = concentric_disk((col + u1) / cols, (row + u2) / rows)
    return radius * np.stack([px, py], axis=-1)


class Stencil:
    """An image-space line stencil: a region of offsets (pixels) symmetric under ``o -> -o``.

    Subclasses define ``contains(offsets (..., 2)) -> bool (...)`` and ``bounding_radius``
    (pixels): every contained offset has norm <= bounding_radius.
    """

    bounding_radius: float

    def contains(self, offsets: np.ndarray) -> np.ndarray:
        raise NotImplementedError

    def table(self) -> tuple[int, float, np.ndarray, np.ndarray]:
        """The stencil for the compiled pair search: (kind 0 disk / 1 square / 2 radial, size
        (radius, half width or radius), profile radii (k,), profile weights (k,)) (see
        kernels.line_kernels.inside)."""
        raise NotImplementedError

    @staticmethod
    def _offsets(offsets) -> np.ndarray:
        o = np.asarray(offsets, dtype=np.float64)
        if o.ndim < 1 or o.shape[-1] != 2:
            raise ValueError(f"offsets must have shape (..., 2), got {o.shape}")
        return o


class DiskStencil(Stencil):
    """The disk ``|o| <= radius`` (pixels)."""

    def __init__(self, radius: float):
        self.radius = _positive("DiskStencil", "radius", radius)
        self.bounding_radius = self.radius

    def contains(self, offsets: np.ndarray) -> np.ndarray:
        """offsets (..., 2) pixels -> bool (...)."""
        o = self._offsets(offsets)
        return np.hypot(o[..., 0], o[..., 1]) <= self.radius

    def table(self):
        return 0, self.radius, np.zeros(1), np.zeros(1)

    def __repr__(self) -> str:
        return f"DiskStencil(radius={self.radius!r})"


class SquareStencil(Stencil):
    """The axis-aligned square ``|x| <= half_width and |y| <= half_width`` (pixels).

    Gives lines with sharper corners (S1.5); its bounding disk has radius ``half_width * sqrt(2)``.
    """

    def __init__(self, half_width: float):
        self.half_width = _positive("SquareStencil", "half_width", half_width)
        self.bounding_radius = self.half_width * math.sqrt(2.0)

    def contains(self, offsets: np.ndarray) -> np.ndarray:
        """offsets (..., 2) pixels -> bool (...)."""
        o = self._offsets(offsets)
        return (np.abs(o[..., 0]) <= self.half_width) & (np.abs(o[..., 1]) <= self.half_width)

    def table(self):
        return 1, self.half_width, np.zeros(1), np.zeros(1)

    def __repr__(self) -> str:
        return f"SquareStencil(half_width={self.half_width!r})"


class RadialStencil(Stencil):
    """A radially symmetric stencil given by a weight profile over the radius.

    radius : outer radius in pixels (> 0); nothing beyond it is inside.
    profile : knots ``[(r, weight), ...]`` with ``r`` a fraction of ``radius`` in [0, 1], strictly
        increasing, and ``weight`` in [0, 1]. The weight at ``|o| / radius`` is linearly interpolated
        between knots and held constant before the first and after the last knot (up to ``radius``).
        An offset is inside where that weight is >= 0.5 (a weight profile of a soft region, cut at
        half). E.g. ``[(0, 1), (1, 1)]`` is the disk, ``[(0, 0), (0.5, 0), (0.5001, 1), (1, 1)]`` a ring.

    ``bounding_radius`` is tight: the largest radius whose weight is >= 0.5 (``contains`` also tests
    it, so no contained offset lies beyond it, whatever the rounding of the interpolation).
    """

    def __init__(self, radius: float, profile):
        self.radius = _positive("RadialStencil", "radius", radius)
        try:
            knots = np.asarray(profile, dtype=np.float64)
        except (TypeError, ValueError):
            raise ValueError(f"RadialStencil profile must be a list of (r, weight) pairs, got {profile!r}") from None
        if knots.ndim != 2 or knots.shape[1] != 2 or knots.shape[0] == 0:
            raise ValueError(f"RadialStencil profile must be a non-empty list of (r, weight) pairs, got {profile!r}")
        r, w = knots[:, 0], knots[:, 1]
        if not np.all(np.isfinite(knots)):
            raise ValueError(f"RadialStencil profile must be finite, got {profile!r}")
        if np.any(r < 0.0) or np.any(r > 1.0) or np.any(np.diff(r) <= 0.0):
            raise ValueError(f"RadialStencil profile radii must be strictly increasing in [0, 1], got {r.tolist()}")
        if np.any(w < 0.0) or np.any(w > 1.0):
            raise ValueError(f"RadialStencil profile weights must lie in [0, 1], got {w.tolist()}")
        inside = np.flatnonzero(w >= 0.5)
        if inside.size == 0:
            raise ValueError(f"RadialStencil profile never reaches weight 0.5 (empty stencil), got {w.tolist()}")
        i = inside[-1]
        if i == len(r) - 1:
            r_max = 1.0
        else:  # the profile crosses 0.5 downwards between knots i and i + 1
            r_max = r[i] + (0.5 - w[i]) / (w[i + 1] - w[i]) * (r[i + 1] - r[i])
        self.profile = [(float(a), float(b)) for a, b in knots]
        self._r, self._w = r, w
        self.bounding_radius = float(self.radius * r_max)

    def weight(self, offsets: np.ndarray) -> np.ndarray:
        """Interpolated profile weight (...) of offsets (..., 2) pixels (0 beyond ``radius``)."""
        o = self._offsets(offsets)
        rho = np.hypot(o[..., 0], o[..., 1]) / self.radius
        return np.where(rho <= 1.0, np.interp(rho, self._r, self._w), 0.0)

    def contains(self, offsets: np.ndarray) -> np.ndarray:
        """offsets (..., 2) pixels -> bool (...): weight >= 0.5 and norm <= bounding_radius."""
        o = self._offsets(offsets)
        return (self.weight(o) >= 0.5) & (np.hypot(o[..., 0], o[..., 1]) <= self.bounding_radius)

    def table(self):
        return 2, self.radius, np.asarray(self._r, np.float64), np.asarray(self._w, np.float64)

    def __repr__(self) -> str:
        return f"RadialStencil(radius={self.radius!r}, profile={self.profile!r})"


def scaled_pixels(px, width, reference_width=None):
    """A size of ``px`` pixels authored at ``reference_width`` pixels of image width, at render ``width``.

    Returns ``px * width / reference_width`` (float or array like ``px``); ``px`` unchanged when
    ``reference_width`` is None. Line widths and stencil radii are given this way so that a style
    looks the same at any resolution.
    """
    if reference_width is None:
        return px
    return px * (_positive("scaled_pixels", "width", width) / _positive("scaled_pixels", "reference_width",
                                                                        reference_width))


def n_theta_for(w_theta: float, M_theta: float, n_max: float = 1024.0) -> float:
    """Number of finite-difference comparisons n with ``M_theta ** n == w_theta`` (S1.5).

    w_theta : target blend weight in (0, 1) (the expected product of n independent comparisons).
    M_theta : probability that one comparison does *not* trigger a line (the expectation of the
        metric, 1 away from edges, 0 at edges).
    n_max : cap (> 0) on the result.
    Returns ``min(ln w / ln M, n_max)`` (a float >= 0, not rounded; see ``stochastic_round``).
    ``M_theta >= 1`` (no comparison ever triggers: no finite n reaches w) returns ``n_max``;
    ``M_theta <= 0`` (every comparison triggers) returns 1, the fewest comparisons that give a line.
    ValueError for w_theta outside (0, 1) or NaN M_theta / n_max.
    """
    w = float(w_theta)
    if not (0.0 < w < 1.0):
        raise ValueError(f"n_theta_for w_theta must lie in (0, 1), got {w_theta!r}")
    M = float(M_theta)
    if math.isnan(M):
        raise ValueError(f"n_theta_for M_theta must be a number, got {M_theta!r}")
    n_max = _positive("n_theta_for", "n_max", n_max)
    if M <= 0.0:
        return min(1.0, n_max)
    if M >= 1.0:
        return n_max
    return min(math.log(w) / math.log(M), n_max)


def stochastic_round(n, u) -> np.ndarray:
    """Round ``n`` to ``floor(n)`` or ``floor(n) + 1`` at random so that ``E[result] = n``.

    n : float or array (finite), broadcast against u. u : array of uniforms in [0, 1).
    Returns int64 array of the broadcast shape: ``floor(n) + (u < n - floor(n))``.
    """
    n = np.asarray(n, dtype=np.float64)
    if not np.all(np.isfinite(n)):
        raise ValueError(f"stochastic_round n must be finite, got {n!r}")
    base = np.floor(n)
    return (base + (np.asarray(u, dtype=np.float64) < n - base)).astype(np.int64)
