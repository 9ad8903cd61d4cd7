"""Feature lines as a style of the SRE: the line dictionary (supplemental S1.2-S1.5).

A ``feature_lines`` style is a vertex test (:attr:`~nlnrc_style.styles.base.Style.vertex_test`)
holding line types. At a vertex of a depth a type detects at, the type draws ``n_theta`` pairs
uniformly from its candidates, {base} + {valid auxiliary paths inside its stencil}
(``method: pairs``; ``west2021``: base-vs-auxiliary pairs only), and the first pair its metric
(:mod:`~nlnrc_style.lines.metrics`) finds straddling a line decides: the line weight
W = prod m(a_i, b_i) is 0 and the path ends there with the line's colour, throughput-weighted
(W and the rest of the path use disjoint random numbers, so E = M^n E[g] + (1 - M^n) c). A
``scaled`` line instead multiplies the radiance leaving the vertex by its colour and goes on.

Several types form a dictionary: front to back (``order: front_to_back``, the default), the
type whose line point (the nearer vertex of its first line-producing pair) is closest to the
camera along the path wins (by more than :data:`NEARER`, else the earlier type in the list);
``order: listed`` takes the first type in list order that fires.
Bound to a BSDF or a shape the style is a material-bound line style, run before the global
dictionary (the run config's ``lines:``); either way the vertex's material style applies only
where no line is drawn.

``n_theta`` is given (``comparisons``) or follows from a target blend weight w
(``blend_weight``): n = ln w / ln M with M the probability that one comparison finds no line at
the centre of a straight feature (a straight edge through the stencil's centre, estimated once
by Monte Carlo over the same candidate distribution); a fractional n is rounded stochastically
at each evaluation, so E[W] = M^n along that edge.
"""

from __future__ import annotations

import math
from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

from ..kernels import line_kernels as LK
from ..styles.base import Style, VertexTestParams, VertexTestResult, register
from .layout import AuxView
from .layout import Layout as L
from .metrics import DEFAULT_THRESHOLD, pair_fires
from .stencil import DiskStencil, RadialStencil, SquareStencil, n_theta_for, stratified_disk

#: Image width at which stencil sizes are given unless ``reference_width`` says otherwise.
REFERENCE_WIDTH = 512
#: Front to back, a line point must be nearer by this fraction of its distance to override an
#: earlier type's (two types that fire on the same outline draw the first one's colour).
NEARER = 0.02


class _Model(BaseModel):
    model_config = ConfigDict(extra="forbid")


class StencilConfig(_Model):
    """A radially symmetric stencil in pixels (at ``reference_width``): a disk of ``radius``, a
    square of ``half_width``, or a ``radial`` profile: (r / radius, weight) knots, r increasing in
    [0, 1], an offset inside where the interpolated weight is >= 0.5."""

    type: Literal["disk", "square", "radial"] = "disk"
    radius: float | None = Field(None, gt=0)
    half_width: float | None = Field(None, gt=0)
    profile: list[tuple[float, float]] | None = None

    @model_validator(mode="after")
    def _complete(self):
        if self.type == "disk" and self.radius is None:
            self.radius = 1.5
        for need in {"disk": ("radius",), "square": ("half_width",), "radial": ("radius", "profile")}[self.type]:
            if getattr(self, need) is None:
                raise ValueError(f"a {self.type} stencil needs '{need}'")
        if self.type == "radial":
            RadialStencil(self.radius, self.profile)  # its own checks, one line each
        return self

    def build(self, scale: float):
        """The stencil at the render's resolution (sizes times ``scale``)."""
        if self.type == "disk":
            return DiskStencil(self.radius * scale)
        if self.type == "square":
            return SquareStencil(self.half_width * scale)
        return RadialStencil(self.radius * scale, self.profile)


class AppearanceConfig(_Model):
    """How a line looks: ``constant`` ends the path with ``colour`` (an emitter-like line: seen
    in reflections and through glass, weighted by the path's throughput), ``emitter`` the same
    with radiance ``colour * strength`` (West 2021's lines that light what sees them), ``scaled``
    multiplies the radiance leaving the vertex by ``colour`` and lets the path go on."""

    type: Literal["constant", "emitter", "scaled"] = "constant"
    colour: list[float] = Field(default_factory=lambda: [0.0, 0.0, 0.0], min_length=3, max_length=3)
    strength: float = Field(1.0, ge=0)

    @field_validator("colour")
    @classmethod
    def _nonneg(cls, v):
        if any(not math.isfinite(c) or c < 0 for c in v):
            raise ValueError("colour components must be finite and >= 0")
        return v


class LineTypeConfig(_Model):
    """One line type of a dictionary."""

    name: str = ""
    #: ``shadow``: a lit-unlit pair on the light connection leaving the vertex (lines.shadows).
    metric: Literal["depth", "normal", "shape", "material", "hit", "albedo", "radiance", "shadow"] = "depth"
    #: Slope threshold (metrics module); None = the metric's default.
    threshold: float | None = Field(None, ge=0)
    #: Minimum on the difference itself (the primal value), in the metric's units.
    min_difference: float = Field(0.0, ge=0)
    stencil: StencilConfig = Field(default_factory=StencilConfig)
    #: n_theta: comparisons per test (fractional: rounded stochastically) ...
    comparisons: float | None = Field(None, gt=0, le=256)
    #: ... or the target blend weight w at the centre of a straight line (n = ln w / ln M).
    blend_weight: float | None = Field(None, gt=0, lt=1)
    appearance: AppearanceConfig = Field(default_factory=AppearanceConfig)
    #: Vertex depths it detects at (0 = seen from the camera, 1 = in a mirror, ...).
    depths: list[int] = Field(default_factory=lambda: [0], min_length=1)
    #: Below the camera vertex, detect only on paths whose every BSDF event so far is of these
    #: kinds (the default: lines in reflections and behind glass, not in diffuse interreflection).
    through: list[Literal["diffuse", "glossy", "delta"]] = Field(default_factory=lambda: ["glossy", "delta"])

    @field_validator("depths")
    @classmethod
    def _depths(cls, v):
        if any(d < 0 or d > 16 for d in v):
            raise ValueError("depths must be between 0 and 16")
        return sorted(set(v))

    @model_validator(mode="after")
    def _n(self):
        if self.comparisons is not None and self.blend_weight is not None:
            raise ValueError("give 'comparisons' or 'blend_weight', not both")
        if self.comparisons is None and self.blend_weight is None:
            self.comparisons = 16.0
        return self


class FeatureLinesParams(VertexTestParams):
    """Line types and the auxiliary paths they share."""

    types: list[LineTypeConfig] = Field(min_length=1)
    order: Literal["front_to_back", "listed"] = "front_to_back"
    #: Auxiliary paths per base path (one set serves every type: the disk of the largest stencil).
    n_aux: int = Field(16, ge=1, le=64)
    method: Literal["pairs", "west2021"] = "pairs"
    #: Prune an auxiliary path whose normal turns further than this from the base's (degrees).
    prune_normal_deg: float = Field(60.0, gt=0, le=180)
    #: Stencil sizes are pixels at this image width (scaled to the render's); None: the render's.
    reference_width: int | None = Field(REFERENCE_WIDTH, ge=1)


class _LineType:
    """A configured line type at the render's resolution."""

    def __init__(self, cfg: LineTypeConfig, scale: float):
        self.cfg = cfg
        self.stencil = cfg.stencil.build(scale)
        kind, size, prof_r, prof_w = self.stencil.table()
        #: The stencil as the compiled search takes it (kernels.line_kernels.inside).
        self.table = (kind, float(size), float(self.stencil.bounding_radius), prof_r, prof_w)
        self.threshold = DEFAULT_THRESHOLD[cfg.metric] if cfg.threshold is None else cfg.threshold
        self.n = cfg.comparisons  # set from blend_weight by FeatureLines.configure
        self.depths = frozenset(cfg.depths)
        bits = {"diffuse": L.EVENT_DIFFUSE, "glossy": L.EVENT_GLOSSY, "delta": L.EVENT_DELTA}
        #: Event kinds that may not occur on the path before a detection.
        self.barred = sum(b for k, b in bits.items() if k not in cfg.through)

    @property
    def n_max(self) -> int:
        return int(math.ceil(self.n))


@register
class FeatureLines(Style):
    """Feature lines by finite-difference pair search over auxiliary paths (LLaT S1)."""

    name = "feature_lines"
    citation = "West, Mukherjee, Yue 2026, LLaT supplemental S1.2-S1.5; West 2021 as method west2021"
    Params = FeatureLinesParams
    needs = frozenset({"aux_frame", "depth"})
    vertex_test = True
    #: Lines are tested where the base path leaves the scene too (a silhouette against the
    #: background is drawn on both sides).
    at_misses = True

    def __init__(self, params: FeatureLinesParams, label: str = ""):
        super().__init__(params, label)
        self.types: list[_LineType] = []
        self.n_random = 0

    # -- set-up at the render's resolution -----------------------------------------------------
    def configure(self, width: int, n_aux: int, radius: float) -> None:
        """Build the types for an image ``width`` pixels wide whose auxiliary offsets are ``n_aux``
        stratified samples in the disk of ``radius`` pixels (n_theta from blend weights)."""
        p = self.p
        scale = 1.0 if p.reference_width is None else width / p.reference_width
        self.types = [_LineType(c, scale) for c in p.types]
        for t in self.types:
            if t.cfg.blend_weight is not None:
                t.n = n_theta_for(t.cfg.blend_weight, self.edge_pass_rate(t, n_aux, radius))
        self.n_random = sum(1 + 2 * t.n_max for t in self.types)
        # The types as arrays for the compiled dictionary (profiles padded to the longest).
        ts = self.types
        kmax = max(len(t.table[3]) for t in ts)

        def pad(a):
            return np.concatenate([a, np.full(kmax - len(a), a[-1])])

        self._kernel = {
            "barred": np.array([t.barred for t in ts], np.int64),
            "cols": np.cumsum([0] + [1 + 2 * t.n_max for t in ts])[:-1].astype(np.int64),
            "n_max": np.array([t.n_max for t in ts], np.int64),
            "n_comp": np.array([t.n for t in ts], np.float64),
            "metric": np.array([LK.METRIC_CODES[t.cfg.metric] for t in ts], np.int64),
            "threshold": np.array([t.threshold for t in ts], np.float64),
            "min_diff": np.array([t.cfg.min_difference for t in ts], np.float64),
            "kind": np.array([t.table[0] for t in ts], np.int64),
            "size": np.array([t.table[1] for t in ts], np.float64),
            "bound": np.array([t.table[2] for t in ts], np.float64),
            "prof_r": np.stack([pad(t.table[3]) for t in ts]),
            "prof_w": np.stack([pad(t.table[4]) for t in ts]),
            "prof_n": np.array([len(t.table[3]) for t in ts], np.int64),
        }

    def stencil_radius(self, width: int) -> float:
        """The largest stencil's bounding radius at an image ``width`` pixels wide."""
        p = self.p
        scale = 1.0 if p.reference_width is None else width / p.reference_width
        return max(c.stencil.build(scale).bounding_radius for c in p.types)

    @property
    def max_depth(self) -> int:
        """The deepest vertex depth a type detects at."""
        return max(max(c.depths) for c in self.p.types)

    def edge_pass_rate(self, t: _LineType, n_aux: int, radius: float, trials: int = 4096) -> float:
        """M_theta: the probability that one comparison of type ``t`` finds no line at the centre
        of a straight edge (random direction, through the base point), by Monte Carlo over the
        candidate distribution (deterministic): the same pair search on synthetic frames whose
        candidates are "hit" on one side of the edge and "miss" on the other."""
        g = np.random.default_rng(0x11E5)
        off = stratified_disk(g.random((trials, n_aux)), g.random((trials, n_aux)), n_aux, radius)
        off = np.concatenate([np.zeros((trials, 1, 2)), off], axis=1)
        phi = g.random(trials) * 2 * math.pi
        side = (off[..., 0] * np.cos(phi)[:, None] + off[..., 1] * np.sin(phi)[:, None]) > 0
        data = np.zeros((trials, L.WIDTH, n_aux + 1))
        data[:, L.VALID] = 1.0
        data[:, L.HIT] = side
        data[:, L.OFF:L.OFF + 2] = off.transpose(0, 2, 1)
        u = g.random((trials, 3))
        fired, _ = LK.search(data, LK.FULL, np.arange(trials), *t.table, u, 1.0, self.p.method == "west2021",
                             LK.METRIC_CODES["hit"], 1.0, 0.0, 0.0, np.zeros(1))
        return float(np.clip(1.0 - fired.mean(), 1e-6, 1.0 - 1e-9))

    # -- the test --------------------------------------------------------------------------------
    def test(self, theta, u: np.ndarray) -> VertexTestResult:
        """The dictionary at m vertices, compiled (line_kernels.dictionary): each type's pair
        search where it detects, the winner by the dictionary's order, its appearance."""
        view = theta.aux_frame
        m = len(view)
        d = int(np.asarray(theta.depth)[0]) if m else 0
        a = self._kernel
        active = np.array([d in t.depths for t in self.types])
        winner = LK.dictionary(view.store, view.layout.offsets, view.refs, np.ascontiguousarray(u), active,
                               a["barred"], a["cols"], a["n_max"], a["n_comp"], a["metric"], a["threshold"],
                               a["min_diff"], a["kind"], a["size"], a["bound"], a["prof_r"], a["prof_w"], a["prof_n"],
                               self.p.method == "west2021", self.p.order == "front_to_back", NEARER,
                               view.pixel_angle, view.emit_lum)
        end = np.zeros(m, bool)
        colour = np.zeros((m, 3))
        scale = None
        for k, t in enumerate(self.types):
            w = winner == k
            if not w.any():
                continue
            ap = t.cfg.appearance
            if ap.type == "scaled":
                scale = np.ones((m, 3)) if scale is None else scale
                scale[w] = ap.colour
            else:
                end[w] = True
                colour[w] = np.asarray(ap.colour) * (ap.strength if ap.type == "emitter" else 1.0)
        return VertexTestResult(end, colour, scale)

    def fired_vs_base(self, view: AuxView, depth: int) -> np.ndarray:
        """(m, N) the auxiliary paths that draw a line against the base at a vertex of ``depth``
        under a type that detects deeper (dropped from the later vertices: S1.5)."""
        m, n1 = len(view), view.store.shape[2]
        out = np.zeros((m, n1 - 1), bool)
        ja = np.zeros((m, n1 - 1), np.int64)
        jb = np.broadcast_to(np.arange(1, n1), (m, n1 - 1))
        for t in self.types:
            # Shadow types compare light connections, which the later edges do not continue.
            if max(t.depths) > depth and t.cfg.metric != "shadow":
                out |= pair_fires(t.cfg.metric, view, ja, jb, t.threshold, t.cfg.min_difference)
        return out
