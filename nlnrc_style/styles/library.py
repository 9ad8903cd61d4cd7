"""The style library. Each class cites the source of its formula.

Shapes: ``I`` (n, 3) linear RGB in, (n, 3) out; luminance is Rec. 709 unless said otherwise.
"""

from __future__ import annotations

from typing import Literal

import numpy as np
from pydantic import Field, field_validator, model_validator

from .base import Style, StyleParams, Theta, luminance, register

RGB = tuple[float, float, float]


def srgb_encode(x: np.ndarray) -> np.ndarray:
    x = np.clip(x, 0.0, None)
    return np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)


def srgb_decode(y: np.ndarray) -> np.ndarray:
    y = np.clip(y, 0.0, None)
    return np.where(y <= 0.04045, y / 12.92, np.power((y + 0.055) / 1.055, 2.4))


@register
class Identity(Style):
    """g(I) = I: the unstyled rendering equation (SRE with g = identity)."""

    name = "identity"
    citation = "West and Mukherjee 2024, SRE Eq. 6 with g = id"
    is_identity = True
    channelwise = True

    def apply(self, I, theta):
        return I

    def scalar(self, x):
        return x


class RampParams(StyleParams):
    #: Colour stops as [position in [0, 1], [r, g, b]], increasing positions.
    stops: list[tuple[float, RGB]] = Field(default_factory=lambda: [(0.0, (0.05, 0.02, 0.1)), (1.0, (1.0, 0.9, 0.6))])
    #: Luminance that maps to ramp position 1.
    scale: float = Field(1.0, gt=0)
    #: Smoothstep inside each segment (the "nonlinear" colour map).
    smooth: bool = False

    @field_validator("stops")
    @classmethod
    def _increasing(cls, v):
        if len(v) < 2:
            raise ValueError("needs at least 2 stops")
        pos = [s[0] for s in v]
        if any(b <= a for a, b in zip(pos, pos[1:], strict=False)):
            raise ValueError("stop positions must increase")
        return v


@register
class Ramp(Style):
    """Colour map of luminance: u = clamp(lum(I) / scale), g = multi-stop lerp of colours at u."""

    name = "ramp"
    citation = "West and Mukherjee 2024, SRE Fig. 7 (colour map as a function of expectation)"
    Params = RampParams

    def apply(self, I, theta):
        pos = np.array([s[0] for s in self.p.stops])
        col = np.array([s[1] for s in self.p.stops])
        u = np.clip(luminance(I) / self.p.scale, pos[0], pos[-1])
        k = np.clip(np.searchsorted(pos, u, side="right") - 1, 0, len(pos) - 2)
        t = (u - pos[k]) / (pos[k + 1] - pos[k])
        if self.p.smooth:
            t = t * t * (3.0 - 2.0 * t)
        return col[k] * (1.0 - t)[:, None] + col[k + 1] * t[:, None]


class CelParams(StyleParams):
    #: Ascending thresholds on u = (R + G + B) / 3.
    thresholds: list[float] = Field(default_factory=lambda: [0.75])
    #: Output brightness of each band (len(thresholds) + 1 values).
    levels: list[float] = Field(default_factory=lambda: [0.4, 0.95])

    @model_validator(mode="after")
    def _bands(self):
        if len(self.levels) != len(self.thresholds) + 1:
            raise ValueError("levels needs one more entry than thresholds")
        if any(b <= a for a, b in zip(self.thresholds, self.thresholds[1:], strict=False)):
            raise ValueError("thresholds must increase")
        return self


@register
class Cel(Style):
    """SRE cel shading: u = (R + G + B) / 3, m(u) = the level of u's band, RGB' = RGB m(u) / u.

    Scaling the colour keeps colour bleeding; u = 0 maps to 0."""

    name = "cel"
    citation = "West and Mukherjee 2024, SRE supplemental S5.2 (cel shading), Fig. 8"
    Params = CelParams

    def apply(self, I, theta):
        u = I.mean(axis=1)
        band = np.searchsorted(np.array(self.p.thresholds), u, side="right")
        m = np.array(self.p.levels)[band]
        scale = np.where(u > 0.0, m / np.where(u > 0.0, u, 1.0), 0.0)
        return I * scale[:, None]


class ToonParams(StyleParams):
    #: Quantisation step of the luminance (sRGB-encoded below 1, linear above).
    width: float = Field(0.25, gt=0)


@register
class Toon(Style):
    """NL-NRC toon: lum = luminance(I), hue = I / lum; lum' = floor(lum / w) w above 1, else
    srgb^-1(floor(srgb(lum) / w) w); g = hue lum'."""

    name = "toon"
    citation = "Tong and Hachisuka 2025 (NL-NRC), ToonSurface in LuisaGroup/practical-stylized"
    Params = ToonParams

    def apply(self, I, theta):
        w = self.p.width
        lum = luminance(I)
        hue = I / np.where(lum > 0, lum, 1.0)[:, None]
        hi = np.floor(lum / w) * w
        lo = srgb_decode(np.floor(srgb_encode(lum) / w) * w)
        lq = np.where(lum > 1.0, hi, lo)
        return np.where((lum > 0)[:, None], hue * lq[:, None], 0.0)


class SaturationParams(StyleParams):
    #: HSV saturation S -> S ** power (power < 1 saturates, > 1 desaturates).
    power: float = Field(0.5, gt=0)


@register
class Saturation(Style):
    """HSV saturation adjustment S' = S^power, keeping hue and value V = max(R, G, B)."""

    name = "saturation"
    citation = "Tong and Hachisuka 2025 (NL-NRC), SaturationAdjust"
    Params = SaturationParams

    def apply(self, I, theta):
        x = np.clip(I, 0.0, None)
        v = x.max(axis=1)
        mn = x.min(axis=1)
        s = np.where(v > 0, (v - mn) / np.where(v > 0, v, 1.0), 0.0)
        s2 = np.power(s, self.p.power)
        ratio = np.where(s > 0, s2 / np.where(s > 0, s, 1.0), 0.0)
        return v[:, None] - (v[:, None] - x) * ratio[:, None]


class GammaParams(StyleParams):
    #: g(x) = x ** (1 / gamma) per channel.
    gamma: float = Field(2.2, gt=0)


@register
class Gamma(Style):
    """Per-channel gamma x^(1/gamma): the SRE power-series example."""

    name = "gamma"
    citation = "West and Mukherjee 2024, SRE Eq. 24 (gamma by a random-prefix power series)"
    Params = GammaParams
    channelwise = True

    def apply(self, I, theta):
        return self.scalar(I)

    def scalar(self, x):
        return np.power(np.clip(x, 0.0, None), 1.0 / self.p.gamma)

    def taylor(self, b: np.ndarray, kmax: int) -> np.ndarray:
        """Coefficients a_k (k = 0..kmax) of x^(1/gamma) expanded about b > 0: (..., kmax + 1)."""
        e = 1.0 / self.p.gamma
        b = np.asarray(b, dtype=np.float64)
        out = np.empty(b.shape + (kmax + 1,))
        binom = 1.0
        for k in range(kmax + 1):
            out[..., k] = binom * np.power(b, e - k)
            binom *= (e - k) / (k + 1)
        return out


class HatchLayer(StyleParams):
    #: World-space normal of the family of slicing planes.
    direction: tuple[float, float, float] = (1.0, 0.0, 0.0)
    period: float = Field(0.05, gt=0)
    phase: float = 0.0
    #: The layer draws when darkness 1 - lum/scale exceeds this.
    threshold: float = Field(0.3, ge=0, le=1)
    #: Stroke width as a fraction of the period (at full darkness if grow is set).
    width: float = Field(0.3, gt=0, le=1)


class HatchParams(StyleParams):
    layers: list[HatchLayer] = Field(default_factory=lambda: [
        HatchLayer(direction=(1, 1, 0), threshold=0.25), HatchLayer(direction=(1, -1, 0), threshold=0.55),
        HatchLayer(direction=(0, 1, 1), threshold=0.8)])
    ink: RGB = (0.02, 0.02, 0.03)
    #: Colour between strokes; ``null`` keeps the radiance (I).
    paper: RGB | None = None
    #: Luminance of "white".
    scale: float = Field(1.0, gt=0)
    #: Strokes widen with darkness beyond the layer's threshold.
    grow: bool = True


@register
class Hatching(Style):
    """Object-space cross-hatching: slicing-plane families; layer j draws where darkness exceeds
    tau_j and frac(<x, d_j> / period + phase) < width (growing with darkness)."""

    name = "hatching"
    citation = "West and Mukherjee 2024, SRE Fig. 12 (object-space cross-hatching)"
    Params = HatchParams
    needs = frozenset({"position"})

    def apply(self, I, theta):
        dark = 1.0 - np.clip(luminance(I) / self.p.scale, 0.0, 1.0)
        stroke = np.zeros(len(I), bool)
        for layer in self.p.layers:
            dvec = np.asarray(layer.direction, dtype=np.float64)
            dvec = dvec / np.linalg.norm(dvec)
            ph = np.mod(theta.position @ dvec / layer.period + layer.phase, 1.0)
            w = layer.width
            if self.p.grow:
                w = w * np.clip((dark - layer.threshold) / max(1.0 - layer.threshold, 1e-9), 0.0, 1.0)
            stroke |= (dark > layer.threshold) & (ph < w)
        base = I if self.p.paper is None else np.broadcast_to(np.asarray(self.p.paper), I.shape)
        return np.where(stroke[:, None], np.asarray(self.p.ink), base)


class HalftoneParams(StyleParams):
    #: Spacing of the 3D dot lattice (world units).
    spacing: float = Field(0.05, gt=0)
    #: Dot radius as a fraction of half the spacing at full darkness.
    radius: float = Field(1.2, gt=0)
    #: Luminance at which dots vanish.
    radius_scale: float = Field(1.0, gt=0)
    #: Optional 3x3 lattice transform (rotation / shear), applied to positions.
    transform: list[list[float]] | None = None
    dark_tone: float = 0.1
    light_tone: float = 1.0
    #: Blend between the halftoned radiance (1) and the radiance (0).
    blend: float = Field(1.0, ge=0, le=1)


@register
class Halftone(Style):
    """Object-space halftone: r = (1 - clamp(lum / radius_scale)) d 0.5 radius; inside the dot of
    the nearest lattice point the radiance is scaled by dark_tone, elsewhere by light_tone."""

    name = "halftone"
    citation = "Tong and Hachisuka 2025 (NL-NRC), HalfToneSurface; SRE halftone (sphere lattice)"
    Params = HalftoneParams
    needs = frozenset({"position"})

    def apply(self, I, theta):
        p = theta.position
        if self.p.transform is not None:
            p = p @ np.asarray(self.p.transform, dtype=np.float64).T
        d = self.p.spacing
        q = np.round(p / d) * d
        dist = np.linalg.norm(p - q, axis=1)
        r = (1.0 - np.clip(luminance(I) / self.p.radius_scale, 0.0, 1.0)) * d * 0.5 * self.p.radius
        tone = np.where(dist < r, self.p.dark_tone, self.p.light_tone)
        out = I * tone[:, None]
        return self.p.blend * out + (1.0 - self.p.blend) * I


class PaletteParams(StyleParams):
    colors: list[RGB] = Field(default_factory=lambda: [(0.05, 0.05, 0.1), (0.6, 0.2, 0.2), (0.9, 0.8, 0.5),
                                                      (0.3, 0.5, 0.7), (0.95, 0.95, 0.9)], min_length=1)


@register
class Palette(Style):
    """Nearest palette colour in sRGB space; at depth > 0 the palette colour is rescaled to keep
    the luminance of I (so indirect light keeps its energy)."""

    name = "palette"
    citation = "Tong and Hachisuka 2025 (NL-NRC), ColorPaletteSurface"
    Params = PaletteParams
    needs = frozenset({"depth"})

    def apply(self, I, theta):
        pal = np.asarray(self.p.colors, dtype=np.float64)
        a = srgb_encode(np.clip(I, 0.0, 1.0))
        k = np.argmin(((a[:, None, :] - srgb_encode(pal)[None]) ** 2).sum(axis=2), axis=1)
        out = pal[k]
        lp = luminance(out)
        keep = luminance(I) / np.where(lp > 0, lp, 1.0)
        deep = np.broadcast_to(np.asarray(theta.depth) > 0, (len(I),))
        return np.where(deep[:, None], out * keep[:, None], out)


class EightBitParams(StyleParams):
    #: Quantisation levels per channel in sRGB (8-bit "3-3-2" colour by default).
    levels: tuple[int, int, int] = (8, 8, 4)


@register
class EightBit(Style):
    """sRGB quantisation to a few levels per channel (8 / 8 / 4), then back to linear."""

    name = "eightbit"
    citation = "Tong and Hachisuka 2025 (NL-NRC), EightBit"
    Params = EightBitParams

    def apply(self, I, theta):
        lv = np.asarray(self.p.levels, dtype=np.float64) - 1.0
        a = np.clip(srgb_encode(I), 0.0, 1.0)
        return srgb_decode(np.round(a * lv) / lv)


class TieDyeParams(StyleParams):
    #: h(x) = amplitude (1 - cos(2 pi frequency x + phase)) / 2 per channel.
    frequency: float = 1.0
    phase: float = 0.0
    amplitude: float = 1.0


@register
class TieDye(Style):
    """Tie-dye: a per-channel cosine of the radiance."""

    name = "tiedye"
    citation = "West and Mukherjee 2024, SRE Fig. 11 and supplemental S5.5 (tie-dye)"
    Params = TieDyeParams
    channelwise = True

    def apply(self, I, theta):
        return self.scalar(I)

    def scalar(self, x):
        return self.p.amplitude * 0.5 * (1.0 - np.cos(2.0 * np.pi * self.p.frequency * x + self.p.phase))


class GoochParams(StyleParams):
    cool: RGB = (0.05, 0.1, 0.45)
    warm: RGB = (0.75, 0.6, 0.15)
    #: Luminance mapped to fully warm.
    scale: float = Field(1.0, gt=0)
    #: Multiply by the radiance's chromaticity (keeps colour bleeding) instead of flat tones.
    keep_hue: bool = False


@register
class Gooch(Style):
    """Gooch warm-to-cool tone as a function of expectation: t = clamp(lum(I) / scale),
    g = (1 - t) cool + t warm (optionally times I / lum(I) for hue)."""

    name = "gooch"
    citation = "Gooch et al. 1998 (warm-cool shading), applied to expected radiance as in SRE"
    Params = GoochParams

    def apply(self, I, theta):
        lum = luminance(I)
        t = np.clip(lum / self.p.scale, 0.0, 1.0)[:, None]
        out = (1.0 - t) * np.asarray(self.p.cool) + t * np.asarray(self.p.warm)
        if self.p.keep_hue:
            hue = I / np.where(lum > 0, lum, 1.0)[:, None]
            out = out * np.where((lum > 0)[:, None], hue, 1.0)
        return out


__all__ = ["Identity", "Ramp", "Cel", "Toon", "Saturation", "Gamma", "Hatching", "Halftone", "Palette",
           "EightBit", "TieDye", "Gooch", "Theta", "Literal"]
