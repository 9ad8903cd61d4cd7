"""Line metrics: does a pair of candidates (base or auxiliary paths at one vertex) straddle a line?

A metric is 0 ("a line") on a pair that straddles a feature and 1 elsewhere (supplemental S1.2,
S1.5). Every metric but ``shadow`` draws a line between a hit and a miss (a visibility jump, an
infinite gradient). The others compare a field f of the two vertices:

* ``shape`` / ``material``: ids differ (silhouettes between objects, material boundaries);
* ``depth``: path lengths from the camera differ by more than ``threshold`` times what a smooth
  surface would give between the two offsets, max(d_a, d_b) * alpha * |o_a - o_b| / cos, with alpha
  the angle of a pixel and cos the larger |n . v| of the two (scale-aware: it does not depend on
  the scene's units, the resolution or the field of view, and a plane never fires with
  ``threshold`` > 1);
* ``normal``: the angle between shading normals, degrees per pixel of offset;
* ``albedo`` / ``radiance``: the luminance of the albedo at the hit (textured where its material
  is) / of the radiance the hit triangle's emitter gives, per pixel of offset;
* ``shadow``: one candidate's connection to the base's light sample is lit and the other's is
  not (a shadow edge; only candidates on the base's surface take part: lines.shadows).

The slope |f_a - f_b| / |o_a - o_b| is a lower bound on the field's gradient in the stencil
(S1.2); ``min_difference`` is a minimum on the difference itself (the primal value), so fine
detail with steep but small steps draws no line. The maths runs compiled
(:mod:`nlnrc_style.kernels.line_kernels`).
"""

from __future__ import annotations

import numpy as np

from ..kernels import line_kernels as LK
from .layout import AuxView

METRICS = tuple(LK.METRIC_CODES)
#: Slope thresholds when a line type gives none (units: see the module docstring).
DEFAULT_THRESHOLD = {"depth": 2.0, "normal": 10.0, "shape": 0.0, "material": 0.0, "hit": 0.0, "albedo": 0.05,
                     "radiance": 0.05, "shadow": 0.0}


def pair_fires(metric: str, view: AuxView, ja: np.ndarray, jb: np.ndarray, threshold: float | None = None,
               min_difference: float = 0.0) -> np.ndarray:
    """Where pairs of candidates straddle a line of ``metric``: ja, jb (m, k) candidate indices
    (0 = base) into the frames of ``view``; returns (m, k) bool (True = a line, metric 0)."""
    if metric not in LK.METRIC_CODES:
        raise ValueError(f"unknown line metric {metric!r} (allowed: {', '.join(METRICS)})")
    t = DEFAULT_THRESHOLD[metric] if threshold is None else threshold
    return LK.pair_fires(view.store, view.layout.offsets, view.refs, np.ascontiguousarray(ja, np.int64),
                         np.ascontiguousarray(jb, np.int64), LK.METRIC_CODES[metric], view.pixel_angle, float(t),
                         float(min_difference), view.emit_lum)
