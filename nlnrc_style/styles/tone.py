"""Image-space tone styles: patterns drawn on the lifted image coordinate ``s`` (LLaT S2).

Every style here reads the theta field ``lifted_s``: (n, 2) float64, the lifted image coordinate
(x, y) in pixels of the film (x to the right, y down) that the lifting module computes at every
path vertex. A pattern drawn on ``s`` instead of the world position follows the objects it is
drawn on into their reflections and refractions (West, Mukherjee and Yue 2026, Lifting Lines and
Tone, supplemental S2; the reconstruction in THEORY section 4.4).

Conventions shared by the module:

* **Resolution.** Periods, widths and radii are pixels at ``reference_width`` (default 512). The
  renderer calls :meth:`ImageSpaceStyle.set_resolution` with the film's width; every length is
  then multiplied by ``k = image_width / reference_width``, so the pattern covers the same
  fraction of the image at any resolution (THEORY 4.4, last item). Phases and widths given as
  fractions of a period are not scaled.
* **Angles.** ``angle_deg`` is measured from the +x axis toward +y (clockwise on the screen,
  since y points down). ``u(a) = (cos a, sin a)``; ``R(-a) s`` are the coordinates of ``s`` in a
  frame rotated by ``a``: ``q = (<s, u(a)>, <s, u(a + 90)>)``.
* **Darkness.** ``l = clamp(lum(I) / scale, 0, 1)`` (Rec. 709), ``delta = 1 - l`` (n,).
* **Output** of the ink styles from the (n,) bool mask ``inked``: mode ``replace`` gives ``ink``
  where inked and ``paper`` elsewhere (``I`` itself when ``paper`` is null); mode ``multiply``
  gives ``I (1 - strength inked)`` (ink and paper unused; setting paper is refused).

Shapes: ``I`` (n, 3) float64 in, (n, 3) float64 out; ``lifted_s`` (n, 2).
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import BaseModel, ConfigDict, Field, ValidationInfo, field_validator

from .base import Style, StyleParams, Theta, luminance, register

RGB = tuple[float, float, float]

_CITE = "West, Mukherjee and Yue 2026 (Lifting Lines and Tone), S2"


class _Strict(BaseModel):
    """A nested parameter block: unknown keys rejected."""

    model_config = ConfigDict(extra="forbid")


def _ascending(v: list[float], what: str) -> None:
    bad = [i for i in range(1, len(v)) if v[i] <= v[i - 1]]
    if bad:
        raise ValueError(f"{what} must increase strictly, got {v} (entry {bad[0]} is not above entry {bad[0] - 1})")


def rotate(s: np.ndarray, angle_deg: float) -> np.ndarray:
    """q = R(-a) s: (n, 2) image coordinates in the frame rotated by ``angle_deg`` (see the
    module docstring): q[:, 0] = <s, u(a)>, q[:, 1] = <s, u(a + 90 deg)>."""
    a = np.deg2rad(angle_deg)
    c, sn = np.cos(a), np.sin(a)
    return np.stack([s[:, 0] * c + s[:, 1] * sn, s[:, 1] * c - s[:, 0] * sn], axis=1)


# --------------------------------------------------------------------------------------------
# The base class: resolution and the lifted coordinate
# --------------------------------------------------------------------------------------------


class ImageSpaceParams(StyleParams):
    """Parameters common to the image-space styles."""

    #: Pattern lengths (periods, widths, radii) are pixels at this image width.
    reference_width: int = Field(512, ge=1)


class ImageSpaceStyle(Style):
    """A style drawn on the lifted image coordinate ``lifted_s`` (pixels).

    ``image_width`` (default ``reference_width``) is the width of the film being rendered, set by
    :meth:`set_resolution`; :attr:`length_scale` = image_width / reference_width multiplies every
    length of the pattern."""

    needs = frozenset({"lifted_s"})
    Params = ImageSpaceParams

    def __init__(self, params: ImageSpaceParams, label: str = ""):
        super().__init__(params, label)
        self.image_width: int = params.reference_width

    def set_resolution(self, width: int) -> None:
        """Render at an image ``width`` pixels wide (the renderer calls this before evaluating)."""
        if isinstance(width, bool) or not isinstance(width, (int, np.integer)) or width < 1:
            raise ValueError(f"style {self.label!r} ({self.name}): image width must be an int >= 1, got {width!r}")
        self.image_width = int(width)

    @property
    def length_scale(self) -> float:
        """k = image_width / reference_width: pattern lengths in pixels of the film are k times the given ones."""
        return self.image_width / self.p.reference_width

    def coords(self, I: np.ndarray, theta: Theta) -> np.ndarray:
        """``lifted_s`` as (n, 2) float64, checked against ``I`` (n, 3)."""
        s = np.asarray(theta.lifted_s, dtype=np.float64)
        if s.shape != (len(I), 2):
            raise ValueError(f"style {self.label!r} ({self.name}): theta.lifted_s has shape {s.shape}, "
                             f"expected {(len(I), 2)}")
        return s


class InkParams(ImageSpaceParams):
    """Parameters of the ink styles (hatching, halftone, screen tone)."""

    #: Luminance of "white": l = clamp(lum(I) / scale, 0, 1), darkness 1 - l.
    scale: float = Field(1.0, gt=0)
    #: ``replace``: ink where inked, paper (or I) elsewhere; ``multiply``: I (1 - strength inked).
    mode: Literal["replace", "multiply"] = "replace"
    #: Ink strength of mode ``multiply`` (1: black strokes).
    strength: float = Field(1.0, ge=0, le=1)
    ink: RGB = (0.02, 0.02, 0.03)
    #: Colour between the marks (mode replace); ``null`` keeps the radiance I.
    paper: RGB | None = None

    @field_validator("paper")
    @classmethod
    def _paper_replaces(cls, v, info: ValidationInfo):
        if v is not None and info.data.get("mode") == "multiply":
            raise ValueError("paper is used by mode 'replace' only (mode 'multiply' keeps I between the marks)")
        return v


class InkStyle(ImageSpaceStyle):
    """An image-space style that inks a mask of the vertices: subclasses implement :meth:`mask`."""

    Params = InkParams

    def darkness(self, I: np.ndarray) -> np.ndarray:
        """delta = 1 - clamp(lum(I) / scale, 0, 1): (n, 3) -> (n,)."""
        return 1.0 - np.clip(luminance(I) / self.p.scale, 0.0, 1.0)

    def mask(self, delta: np.ndarray, s: np.ndarray) -> np.ndarray:  # pragma: no cover - interface
        """Inked vertices: delta (n,) darkness, s (n, 2) lifted coordinate in pixels -> (n,) bool."""
        raise NotImplementedError

    def compose(self, I: np.ndarray, inked: np.ndarray) -> np.ndarray:
        """The output colour from the mask (module docstring, Output)."""
        p = self.p
        if p.mode == "multiply":
            return I * (1.0 - p.strength * inked.astype(np.float64))[:, None]
        base = I if p.paper is None else np.broadcast_to(np.asarray(p.paper, dtype=np.float64), I.shape)
        return np.where(inked[:, None], np.asarray(p.ink, dtype=np.float64), base)

    def apply(self, I, theta):
        I = np.asarray(I, dtype=np.float64)
        return self.compose(I, self.mask(self.darkness(I), self.coords(I, theta)))


# --------------------------------------------------------------------------------------------
# Hatching
# --------------------------------------------------------------------------------------------


class ImageHatchLayer(_Strict):
    """One family of parallel strokes."""

    #: Direction u = (cos, sin) across the strokes (the strokes run perpendicular to it).
    angle_deg: float = 45.0
    #: Stroke spacing along u, pixels at reference_width.
    period: float = Field(6.0, gt=0)
    #: Offset of the strokes, a fraction of the period.
    phase: float = 0.0
    #: The layer draws where darkness exceeds tau.
    threshold: float = Field(0.3, ge=0, le=1)
    #: Stroke width as a fraction of the period (at full darkness when grow is set).
    width: float = Field(0.35, gt=0, le=1)


class ImageHatchingParams(InkParams):
    layers: list[ImageHatchLayer] = Field(default_factory=lambda: [
        ImageHatchLayer(angle_deg=45.0, threshold=0.3), ImageHatchLayer(angle_deg=-45.0, threshold=0.6),
        ImageHatchLayer(angle_deg=0.0, threshold=0.85)], min_length=1)
    #: Strokes widen with darkness beyond the layer's threshold (else constant width).
    grow: bool = True


@register
class ImageHatching(InkStyle):
    """Image-space cross-hatching on the lifted coordinate.

    Layer j (direction u_j = (cos a_j, sin a_j), period p_j = k period_j px, phase phi_j,
    threshold tau_j, width w_j) inks

        H_j(s) = [delta > tau_j] and [frac(<s, u_j> / p_j + phi_j) < w_j(delta)],
        w_j(delta) = w_j clamp((delta - tau_j) / (1 - tau_j), 0, 1)   (grow; else w_j),

    and a vertex is inked where any H_j is. delta (n,), s (n, 2) px, k = image_width / reference_width."""

    name = "image_hatching"
    citation = f"{_CITE}; hatching H_j as reconstructed in THEORY 4.4"
    Params = ImageHatchingParams

    def mask(self, delta, s):
        k = self.length_scale
        inked = np.zeros(len(delta), bool)
        for layer in self.p.layers:
            a = np.deg2rad(layer.angle_deg)
            along = s @ np.array([np.cos(a), np.sin(a)])
            ph = np.mod(along / (layer.period * k) + layer.phase, 1.0)
            tau = layer.threshold
            w = layer.width
            if self.p.grow:
                w = w * np.clip((delta - tau) / max(1.0 - tau, 1e-12), 0.0, 1.0)
            inked |= (delta > tau) & (ph < w)
        return inked


# --------------------------------------------------------------------------------------------
# Halftone
# --------------------------------------------------------------------------------------------


class ImageHalftoneParams(InkParams):
    #: Rotation of the dot grid (45: the classic screen angle of black).
    angle_deg: float = 45.0
    #: Grid spacing, pixels at reference_width.
    period: float = Field(8.0, gt=0)
    #: Dot radius multiplier (1: the inked area fraction equals delta while dots do not touch).
    gain: float = Field(1.0, gt=0)


@register
class ImageHalftone(InkStyle):
    """Amplitude-modulated halftone on a rotated square grid of the lifted coordinate.

    q = R(-angle) s (n, 2), p = k period, cell centre c = p round(q / p),
    r(delta) = gain p sqrt(delta / pi); inked iff |q - c| < r(delta).

    The dots of all cells have the same radius r at a vertex, and the centre nearest q is c, so
    "|q - c| < r" is exactly "q lies in some dot": where dots overlap (r > p / 2) the union of all
    dots is tested, not just the cell's own, and coverage is monotone in delta. The inked area
    fraction is gain^2 delta while gain^2 delta <= pi / 4 (dots apart); it reaches 1 at
    gain^2 delta >= pi / 2 (the cell corners are covered)."""

    name = "image_halftone"
    citation = f"{_CITE}; halftone as reconstructed in THEORY 4.4"
    Params = ImageHalftoneParams

    def mask(self, delta, s):
        p = self.p.period * self.length_scale
        q = rotate(s, self.p.angle_deg)
        d = q - p * np.round(q / p)
        r = self.p.gain * p * np.sqrt(delta / np.pi)
        return np.einsum("ij,ij->i", d, d) < r * r


# --------------------------------------------------------------------------------------------
# Screen tone
# --------------------------------------------------------------------------------------------


class ScreenToneLevel(_Strict):
    """One screentone sheet: fixed-size dots on a rotated square grid."""

    #: The tone applies where darkness exceeds this (up to the next tone's threshold).
    threshold: float = Field(ge=0, lt=1)
    #: Grid spacing, pixels at reference_width.
    period: float = Field(gt=0)
    #: Dot radius, pixels at reference_width (constant inside the tone).
    radius: float = Field(gt=0)
    angle_deg: float = 45.0


class ScreenToneParams(InkParams):
    #: Tones by ascending threshold; darker tones should have denser or larger dots.
    tones: list[ScreenToneLevel] = Field(default_factory=lambda: [
        ScreenToneLevel(threshold=0.3, period=8.0, radius=1.6), ScreenToneLevel(threshold=0.55, period=6.0, radius=1.9),
        ScreenToneLevel(threshold=0.8, period=5.0, radius=2.2)], min_length=1)

    @field_validator("tones")
    @classmethod
    def _ascending_tones(cls, v):
        _ascending([t.threshold for t in v], "tone thresholds")
        return v


@register
class ScreenTone(InkStyle):
    """Manga screentone: piecewise-constant dot screens chosen by darkness.

    With ascending thresholds t_0 < ... < t_{T-1}, a vertex takes tone j = #{i : delta > t_i} - 1,
    the darkest whose threshold delta exceeds (none when delta <= t_0: no ink). Inside tone j,
    q = R(-angle_j) s, p = k period_j, c = p round(q / p): inked iff |q - c| < k radius_j. The dot
    size is constant inside a tone region (unlike image_halftone, whose radius follows delta)."""

    name = "screen_tone"
    citation = (f"{_CITE} (tone on the lifted coordinate); fixed-size screentone dots: this project's "
                "piecewise-constant variant of the THEORY 4.4 halftone")
    Params = ScreenToneParams

    def tone_index(self, delta: np.ndarray) -> np.ndarray:
        """(n,) int: the tone each vertex takes, -1 for none."""
        thr = np.array([t.threshold for t in self.p.tones])
        return (delta[:, None] > thr[None, :]).sum(axis=1) - 1

    def mask(self, delta, s):
        k = self.length_scale
        j = self.tone_index(delta)
        inked = np.zeros(len(delta), bool)
        for i, tone in enumerate(self.p.tones):
            sel = np.flatnonzero(j == i)
            if len(sel) == 0:
                continue
            p = tone.period * k
            q = rotate(s[sel], tone.angle_deg)
            d = q - p * np.round(q / p)
            inked[sel] = np.einsum("ij,ij->i", d, d) < (tone.radius * k) ** 2
        return inked


# --------------------------------------------------------------------------------------------
# Cel bands with thresholds varying across the image
# --------------------------------------------------------------------------------------------


class CelWave(_Strict):
    """A sinusoidal threshold offset amplitude sin(2 pi (<s, u> / (k period) + phase))."""

    amplitude: float = 0.1
    #: Wavelength, pixels at reference_width.
    period: float = Field(64.0, gt=0)
    #: Direction u = (cos, sin) along which the offset oscillates.
    angle_deg: float = 0.0
    #: Fraction of the period.
    phase: float = 0.0


class ImageCelParams(ImageSpaceParams):
    #: Ascending thresholds on u = (R + G + B) / 3 (at the origin, before the wave).
    thresholds: list[float] = Field(default_factory=lambda: [0.75])
    #: Output brightness of each band (len(thresholds) + 1 values).
    levels: list[float] = Field(default_factory=lambda: [0.4, 0.95])
    #: Change of every threshold per image width along x and y (s / image_width).
    gradient: tuple[float, float] = (0.0, 0.0)
    #: Where the gradient adds nothing, in image widths ((0.5, 0.5): the centre of a square image;
    #: a W x H image's centre is (0.5, 0.5 H / W)).
    origin: tuple[float, float] = (0.5, 0.5)
    wave: CelWave | None = None

    @field_validator("thresholds")
    @classmethod
    def _ascending_thresholds(cls, v):
        _ascending(v, "thresholds")
        return v

    @field_validator("levels")
    @classmethod
    def _one_per_band(cls, v, info: ValidationInfo):
        t = info.data.get("thresholds")
        if t is not None and len(v) != len(t) + 1:
            raise ValueError(f"levels needs len(thresholds) + 1 = {len(t) + 1} entries (one per band), got {len(v)}")
        return v


@register
class ImageCel(ImageSpaceStyle):
    """SRE cel shading whose band thresholds vary across the image.

    u = (R + G + B) / 3 (n,); offset(s) = <gradient, s / image_width - origin>
    + amplitude sin(2 pi (<s, u_w> / (k period_w) + phase_w)) (the wave term only when ``wave``
    is set; u_w = (cos, sin) of its angle); band b = #{i : u >= t_i + offset(s)}, m = levels[b],
    RGB' = RGB m / u (u = 0 -> 0). With a zero gradient and no wave this is the library's ``cel``
    exactly. s / image_width makes the gradient resolution-independent."""

    name = "image_cel"
    citation = (f"{_CITE} (s in theta of every style: image-varying cel cutoffs, THEORY 4.3 item 6); "
                "cel bands of West and Mukherjee 2024, SRE supplemental S5.2")
    Params = ImageCelParams

    def offset(self, s: np.ndarray) -> np.ndarray:
        """(n,) threshold offset at s (n, 2) px."""
        p = self.p
        off = np.zeros(len(s))
        if p.gradient != (0.0, 0.0):
            off = (s / self.image_width - np.asarray(p.origin)) @ np.asarray(p.gradient, dtype=np.float64)
        if p.wave is not None:
            w = p.wave
            a = np.deg2rad(w.angle_deg)
            along = s @ np.array([np.cos(a), np.sin(a)])
            off = off + w.amplitude * np.sin(2.0 * np.pi * (along / (w.period * self.length_scale) + w.phase))
        return off

    def apply(self, I, theta):
        I = np.asarray(I, dtype=np.float64)
        s = self.coords(I, theta)
        u = I.mean(axis=1)
        t = np.asarray(self.p.thresholds, dtype=np.float64)
        band = (u[:, None] >= t[None, :] + self.offset(s)[:, None]).sum(axis=1)
        m = np.asarray(self.p.levels, dtype=np.float64)[band]
        scale = np.where(u > 0.0, m / np.where(u > 0.0, u, 1.0), 0.0)
        return I * scale[:, None]


__all__ = ["ImageSpaceStyle", "InkStyle", "ImageHatching", "ImageHalftone", "ScreenTone", "ImageCel", "rotate"]
