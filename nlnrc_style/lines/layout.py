"""The fields of an auxiliary frame (one vertex of a base path and of its auxiliary paths).

Kept apart from :mod:`~nlnrc_style.lines.frames` (which traces them) so that line styles, metrics
and kernels read frames without importing the integrators.
"""

from __future__ import annotations

import numpy as np


class Layout:
    """Fields of a frame, field-major: a frame is (WIDTH, 1 + n_aux), column 0 the base path.

    valid : 1 when the path reached this vertex (traced, not pruned) ; hit : 1 on a surface ;
    off : (2) image offset in pixels (0 for the base) ; p, n : (3) point, shading normal (facing
    the viewer for two-sided materials) ; d : (3) incoming unit direction ; shape, mat : ids (-1:
    miss) ; dist : path length from the camera (inf: miss) ; tri : the triangle hit (-1: miss) ;
    s : (3) the shading tangent (anisotropic BSDFs orient their microfacets by it) ; events (the
    base column only): the kinds of BSDF events the base path took to reach the vertex, a bit
    mask of EVENT_DIFFUSE, EVENT_GLOSSY, EVENT_DELTA."""

    VALID, HIT, OFF, P, N, D, SHAPE, MAT, DIST, TRI, S, EVENTS = 0, 1, 2, 4, 7, 10, 13, 14, 15, 16, 17, 20
    WIDTH = 21
    EVENT_DIFFUSE, EVENT_GLOSSY, EVENT_DELTA = 1, 2, 4


class AuxView:
    """The frames of m vertices: rows ``refs`` (m,) of ``store`` (n, Layout.WIDTH, 1 + n_aux)
    (the block pool's nodes, not copied); column 0 of a frame is the base.

    Indexing takes vertices (``view[idx]``); :attr:`data` gathers the m frames. ``pixel_angle``
    (radians per pixel) converts image offsets to angles for scale-aware depth thresholds;
    ``albedo_lum`` (n_materials,) and ``emit_lum`` (n_triangles,) are the scene's albedo and
    emitted-radiance luminances."""

    def __init__(self, store: np.ndarray, refs: np.ndarray | None, pixel_angle: float, albedo_lum: np.ndarray,
                 emit_lum: np.ndarray):
        self.store = store
        self.refs = np.arange(len(store)) if refs is None else np.asarray(refs, np.int64)
        self.pixel_angle = pixel_angle
        self.albedo_lum = albedo_lum
        self.emit_lum = emit_lum

    def __len__(self) -> int:
        return len(self.refs)

    def __getitem__(self, idx) -> "AuxView":
        return AuxView(self.store, self.refs[idx], self.pixel_angle, self.albedo_lum, self.emit_lum)

    @property
    def data(self) -> np.ndarray:
        """(m, WIDTH, 1 + n_aux) the frames (a copy)."""
        return self.store[self.refs]

    def field(self, c: int, width: int = 1) -> np.ndarray:
        """Field ``c`` of every candidate: (m, 1 + n_aux), or (m, 1 + n_aux, width)."""
        if width == 1:
            return self.store[self.refs, c]
        return self.store[self.refs, c:c + width].transpose(0, 2, 1)
