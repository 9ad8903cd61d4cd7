"""The fields of an auxiliary frame (one vertex of a base path and of its auxiliary paths).

Kept apart from :mod:`~nlnrc_style.lines.frames` (which traces them) so that line styles, metrics
and kernels read frames without importing the integrators.
"""

from __future__ import annotations

import numpy as np

#: The fields a frame can hold, in storage order, and their widths (floats).
FIELDS = (("valid", 1), ("hit", 1), ("off", 2), ("p", 3), ("n", 3), ("d", 3), ("shape", 1), ("mat", 1),
          ("dist", 1), ("tri", 1), ("s", 3), ("events", 1), ("lit", 1), ("alb", 1))
#: What every frame holds: the pair search reads whether a candidate was reached and hit, its
#: image offset (the stencil) and its path length (the line's distance, front to back).
ALWAYS = frozenset({"valid", "hit", "off", "dist"})
#: What the metrics read besides :data:`ALWAYS` (lines.metrics; ``hit`` reads nothing more;
#: ``shadow`` reads ``lit``, which connecting each candidate's vertex to the light needs the
#: point, normal, shape and triangle for: lines.shadows).
METRIC_FIELDS = {"depth": {"n", "d"}, "normal": {"n"}, "shape": {"shape"}, "material": {"mat"}, "hit": set(),
                 "albedo": {"alb"}, "radiance": {"tri"}, "shadow": {"p", "n", "shape", "tri", "lit"}}
#: What extending the auxiliary paths by one more edge reads (frames above the deepest
#: detection depth): the vertex, its normal and incoming direction, the shape (pruning), the
#: triangle (ray offsets), the material (anisotropy) and the base path's event kinds; ``s`` is
#: added when the scene has an anisotropic material.
CONTINUE_FIELDS = frozenset({"p", "n", "d", "shape", "mat", "tri", "events"})


def _offsets(fields) -> tuple[np.ndarray, int]:
    out, at = np.full(len(FIELDS), -1, np.int64), 0
    for k, (name, width) in enumerate(FIELDS):
        if name in fields:
            out[k] = at
            at += width
    return out, at


_FULL, _FULL_WIDTH = _offsets({name for name, _ in FIELDS})


class Layout:
    """Where the fields of a frame are: a frame is (WIDTH, 1 + n_aux) float64, field-major,
    column 0 the base path.

    valid : 1 when the path reached this vertex (traced, not pruned) ; hit : 1 on a surface ;
    off : (2) image offset in pixels (0 for the base) ; p, n : (3) point, shading normal (facing
    the viewer for two-sided materials) ; d : (3) incoming unit direction ; shape, mat : ids (-1:
    miss) ; dist : path length from the camera (inf: miss) ; tri : the triangle hit (-1: miss) ;
    s : (3) the shading tangent (anisotropic BSDFs orient their microfacets by it) ; events (the
    base column only): the kinds of BSDF events the base path took to reach the vertex, a bit
    mask of EVENT_DIFFUSE, EVENT_GLOSSY, EVENT_DELTA ; lit : at the depths shadow lines detect
    at, 1 where the candidate's connection to the base's light sample is lit, 0 where not, -1
    where it is no candidate (lines.shadows) ; alb : the luminance of the material's albedo at the
    hit, textured where the material is (-1: miss).

    The class attributes (``Layout.P``, ``Layout.WIDTH``, ...) place every field (synthetic frames
    of tests and estimates use them). An instance, ``Layout(fields)``, holds only ``fields``
    (names of :data:`FIELDS`; those of :data:`ALWAYS` are added): its attributes of the same names
    are the row of each field in that frame, -1 for a field it does not hold, ``WIDTH`` its
    width and ``offsets`` (13,) int64 the rows in :data:`FIELDS` order, as the compiled kernels
    take them."""

    VALID, HIT, OFF, P, N, D, SHAPE, MAT, DIST, TRI, S, EVENTS, LIT, ALB = map(int, _FULL)
    WIDTH = _FULL_WIDTH
    #: (14,) the rows of every field of the full frame.
    OFFSETS = _FULL
    EVENT_DIFFUSE, EVENT_GLOSSY, EVENT_DELTA = 1, 2, 4

    def __init__(self, fields=None):
        names = {name for name, _ in FIELDS}
        fields = names if fields is None else set(fields) | ALWAYS
        unknown = fields - names
        if unknown:
            raise ValueError(f"unknown frame fields {sorted(unknown)} (allowed: {', '.join(sorted(names))})")
        self.fields = frozenset(fields)
        self.offsets, self.WIDTH = _offsets(fields)
        (self.VALID, self.HIT, self.OFF, self.P, self.N, self.D, self.SHAPE, self.MAT, self.DIST, self.TRI, self.S,
         self.EVENTS, self.LIT, self.ALB) = (int(o) for o in self.offsets)

    @classmethod
    def for_lines(cls, metrics, continues: bool, anisotropic: bool) -> "Layout":
        """The frame that line types of ``metrics`` need: their metrics' fields, and with
        ``continues`` (frames are extended deeper) what the next edge reads (``s`` only when
        ``anisotropic``)."""
        fields = set(ALWAYS)
        for m in metrics:
            fields |= METRIC_FIELDS[m]
        if continues:
            fields |= CONTINUE_FIELDS | ({"s"} if anisotropic else set())
        return cls(fields)

    def __repr__(self) -> str:
        return f"Layout({', '.join(n for n, _ in FIELDS if n in self.fields)}; width {self.WIDTH})"


class AuxView:
    """The frames of m vertices: rows ``refs`` (m,) of ``store`` (n, layout.WIDTH, 1 + n_aux)
    (the block pool's nodes, not copied); column 0 of a frame is the base.

    Indexing takes vertices (``view[idx]``); :attr:`data` gathers the m frames. ``pixel_angle``
    (radians per pixel) converts image offsets to angles for scale-aware depth thresholds;
    ``emit_lum`` (n_triangles,) is the luminance of the radiance each triangle emits; ``layout``
    places the fields (None: the full :class:`Layout`)."""

    def __init__(self, store: np.ndarray, refs: np.ndarray | None, pixel_angle: float, emit_lum: np.ndarray,
                 layout: Layout | None = None):
        self.store = store
        self.refs = np.arange(len(store)) if refs is None else np.asarray(refs, np.int64)
        self.pixel_angle = pixel_angle
        self.emit_lum = emit_lum
        self.layout = Layout() if layout is None else layout

    def __len__(self) -> int:
        return len(self.refs)

    def __getitem__(self, idx) -> "AuxView":
        return AuxView(self.store, self.refs[idx], self.pixel_angle, self.emit_lum, self.layout)

    @property
    def data(self) -> np.ndarray:
        """(m, WIDTH, 1 + n_aux) the frames (a copy)."""
        return self.store[self.refs]

    def field(self, c: int, width: int = 1) -> np.ndarray:
        """The field at row ``c`` of every candidate: (m, 1 + n_aux), or (m, 1 + n_aux, width)."""
        if c < 0:
            raise KeyError(f"this frame does not hold the field asked for ({self.layout!r})")
        if width == 1:
            return self.store[self.refs, c]
        return self.store[self.refs, c:c + width].transpose(0, 2, 1)
