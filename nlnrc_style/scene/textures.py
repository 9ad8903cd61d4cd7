"""Texture plugins (Mitsuba's ``bitmap`` and ``checkerboard``) and the tables the kernels read.

A BSDF parameter that Mitsuba lets a texture drive may hold a texture dict (or a ``ref`` to a
top-level one). The loader resolves the material with the texture's mean in its place (what
Mitsuba uses for the constants derived from a texture, such as a plastic's specular sampling
weight) and records a :class:`Binding`: which slots of the material's packed row the texture
overwrites at a hit, and how (kernels.texture_kernels, where the conventions are written).
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError
from ..kernels import texture_kernels as TK
from .images import read_image_linear
from .params import ParamSpec, parse_params
from .transforms import parse_transform

TEXTURE_PLUGINS = ("bitmap", "checkerboard")
_FILTERS = ("bilinear", "nearest")
_WRAPS = ("repeat", "mirror", "clamp")
_BITMAP_SPECS = {"filename": ParamSpec("str", None), "filter_type": ParamSpec("str", "bilinear", choices=_FILTERS),
                 "wrap_mode": ParamSpec("str", "repeat", choices=_WRAPS), "raw": ParamSpec("bool", False)}
_CHECKER_SPECS = {"color0": ParamSpec("rgb", np.full(3, 0.4)), "color1": ParamSpec("rgb", np.full(3, 0.2))}
#: Texels a bitmap may hold (a guard against reading a corrupt header as a huge image).
MAX_TEXELS = 1 << 27


@dataclass
class Texture:
    """One texture: ``kind`` TEX_BITMAP / TEX_CHECKER ; img (H, W, 3) float32 linear RGB (bitmaps)
    ; filter 0 nearest / 1 bilinear ; wrap WRAP_* ; to_uv (2, 3) affine map of uv ; color0, color1
    (3,) (checkerboards) ; name (for messages)."""

    kind: int
    name: str
    img: np.ndarray | None = None
    filter: int = 1
    wrap: int = TK.WRAP_REPEAT
    to_uv: np.ndarray | None = None
    color0: np.ndarray | None = None
    color1: np.ndarray | None = None

    def mean(self) -> np.ndarray:
        """Mean RGB (3,) over the texture (Mitsuba's ``Texture::mean``)."""
        if self.kind == TK.TEX_CHECKER:
            return (self.color0 + self.color1) / 2.0
        return self.img.reshape(-1, 3).mean(axis=0, dtype=np.float64)

    def meta_row(self, offset: int) -> np.ndarray:
        row = np.zeros(TK.META)
        row[0] = self.kind
        row[1] = offset
        if self.img is not None:
            row[2], row[3], row[4] = self.img.shape[1], self.img.shape[0], 3
        row[5], row[6] = self.filter, self.wrap
        row[7:13] = self.to_uv.reshape(-1)
        if self.color0 is not None:
            row[13:16], row[16:19] = self.color0, self.color1
        return row


def constant_texture(rgb, name: str) -> Texture:
    """A texture of one colour ``rgb`` (3,) everywhere (a checkerboard of two equal colours), for a
    parameter the kernels read per hit that was given as a constant."""
    c = np.asarray(rgb, np.float64).reshape(3)
    return Texture(TK.TEX_CHECKER, name, to_uv=np.array([[1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]), color0=c.copy(),
                   color1=c.copy())


def is_texture(value) -> bool:
    return isinstance(value, dict) and value.get("type") in TEXTURE_PLUGINS


def _to_uv(value, key: str) -> np.ndarray:
    """Mitsuba's 2D map of a 4x4 ``to_uv``: rows (m00, m01, m03) and (m10, m11, m13)."""
    m = parse_transform(value, key)
    return np.array([[m[0, 0], m[0, 1], m[0, 3]], [m[1, 0], m[1, 1], m[1, 3]]])


def parse_texture(d: dict, key: str, base_dir: str) -> Texture:
    """A ``bitmap`` or ``checkerboard`` dict as a :class:`Texture`; one-line errors name ``key``."""
    t = d["type"]
    body = {k: v for k, v in d.items() if k not in ("type", "id", "to_uv")}
    to_uv = _to_uv(d.get("to_uv"), f"{key}.to_uv")
    if t == "checkerboard":
        vals = parse_params(_CHECKER_SPECS, body, key, t)
        return Texture(TK.TEX_CHECKER, key, to_uv=to_uv, color0=vals["color0"], color1=vals["color1"])
    vals = parse_params(_BITMAP_SPECS, body, key, t)
    fn = vals.get("filename")
    if fn is None:
        raise ConfigError("a bitmap needs a 'filename'", key)
    path = fn if os.path.isabs(fn) else os.path.join(base_dir, fn)
    if not os.path.isfile(path):
        raise ConfigError(f"texture file not found: {path}", f"{key}.filename")
    try:
        img = read_image_linear(path, raw=vals["raw"])
    except Exception as e:  # noqa: BLE001 (any unreadable image is the same one-line error)
        raise ConfigError(f"cannot read the texture {path}: {type(e).__name__}: {e}", f"{key}.filename") from None
    if img.ndim != 3 or img.shape[0] < 1 or img.shape[1] < 1 or img.shape[0] * img.shape[1] > MAX_TEXELS:
        raise ConfigError(f"the texture {path} has an unusable size {img.shape[:2]}", f"{key}.filename")
    if not np.all(np.isfinite(img)):
        raise ConfigError(f"the texture {path} has non-finite texels", f"{key}.filename")
    return Texture(TK.TEX_BITMAP, key, img=np.ascontiguousarray(img, np.float32),
                   filter=1 if vals["filter_type"] == "bilinear" else 0, wrap=_WRAPS.index(vals["wrap_mode"]),
                   to_uv=to_uv)


@dataclass
class Binding:
    """A texture driving ``nch`` (1 or 3) slots of a material's packed row from ``slot``, by
    ``mode`` (kernels.texture_kernels.MODE_*) with constant ``k``; ``albedo``: it also gives the
    material's albedo."""

    texture: Texture
    slot: int
    nch: int
    mode: int = TK.MODE_DIRECT
    k: float = 0.0
    albedo: bool = False
    #: The row it writes at a hit: 0 the material's own, 1 or 2 a blend's first or second nested BSDF's.
    sub: int = 0


def stand_in(tex: Texture, spec: ParamSpec, key: str):
    """The constant a texture stands for while a material resolves: its mean (its luminance for
    a float parameter), checked against the parameter's bounds."""
    from .params import parse_value

    mean = tex.mean()
    if spec.kind == "rgb":
        return parse_value(spec, mean.tolist(), key)
    return parse_value(spec, float(np.dot(TK.LUM, mean)), key)


def pack(material_bindings: list[list[Binding]], row_used: np.ndarray,
         others: list[Texture | None] = ()) -> tuple[np.ndarray, ...]:
    """Kernel tables (mat_tex (M, 4), bind (B, BIND), meta (X, META), data float32) of the
    bindings of each material, whose BSDF reads the first ``row_used[m]`` slots of its row
    (kernels.texture_kernels), and the index (-1: None) of each of ``others`` in them (an
    emitter's radiance texture)."""
    textures: list[Texture] = []
    index: dict[int, int] = {}
    for t in [b.texture for bs in material_bindings for b in bs] + [t for t in others if t is not None]:
        if id(t) not in index:
            index[id(t)] = len(textures)
            textures.append(t)
    meta = np.zeros((max(len(textures), 1), TK.META))
    chunks, off = [np.zeros(1, np.float32)], 0
    for i, t in enumerate(textures):
        meta[i] = t.meta_row(off)
        if t.img is not None:
            chunks.append(t.img.reshape(-1))
            off += t.img.size
    data = np.concatenate(chunks[1:] + [chunks[0]]).astype(np.float32)
    mat_tex = np.zeros((len(material_bindings), 4), np.int64)
    rows = []
    for m, bs in enumerate(material_bindings):
        kids = int(any(b.sub == 1 for b in bs)) | 2 * int(any(b.sub == 2 for b in bs))
        mat_tex[m] = len(rows), len(bs), row_used[m], kids
        for b in bs:
            rows.append([index[id(b.texture)], b.slot, b.nch, b.mode, b.k, float(b.albedo), b.sub])
    bind = np.array(rows, np.float64).reshape(-1, TK.BIND)
    return mat_tex, bind, meta, data, np.array([-1 if t is None else index[id(t)] for t in others], np.int64)
