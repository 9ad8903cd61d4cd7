"""Mitsuba 3 (``scalar_rgb``) as a referee: convert our scene dicts, render both, compare by blocks.

``to_mitsuba(d, base_dir)`` turns one of our (Mitsuba-vocabulary) scene dicts into a dict for
``mi.load_dict``: ``ref`` BSDFs are inlined, ``to_world`` forms become ``mi.ScalarTransform4f``
built with Mitsuba's own chain (so our transform parser is checked, not reused), bare colours
become ``{type: rgb}``, relative mesh filenames are resolved (the film's filter stays: both
default to gaussian), and parameters whose default differs between the two (the microfacet
``distribution``) are made explicit with our default.

``render_both(d, spp, reps)`` renders the scene ``reps`` times with independent seeds on each
side and returns, per side, the mean image and the variance of that mean estimated from the
spread across the seeds; ``compare(a, b)`` reduces both to pixel blocks and returns z-scores
``(mean_a - mean_b) / sqrt(var_a + var_b)`` per block and channel, plus the same for the global
mean per channel.
"""

from __future__ import annotations

import copy
import os
import time
from dataclasses import dataclass, field

import numpy as np

from nlnrc_style.bsdfs import BSDF_PLUGINS
from nlnrc_style.integrators import PathTracer
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.tracing import EmbreeTracer

_mi = None


def mitsuba():
    """The ``mitsuba`` module with the ``scalar_rgb`` variant set (imported once)."""
    global _mi
    if _mi is None:
        import mitsuba as mi

        mi.set_variant("scalar_rgb")
        _mi = mi
    return _mi


_SHAPES = ("rectangle", "cube", "disk", "sphere", "obj", "ply", "stl", "gltf", "glb", "off")
_SPECTRUM_KEYS = ("reflectance", "diffuse_reflectance", "specular_reflectance", "specular_transmittance",
                  "radiance", "intensity", "eta", "k", "base_color")


# -- transforms ------------------------------------------------------------------------------
def _to_transform(value):
    """Our ``to_world`` value -> ``mi.ScalarTransform4f``, composed with Mitsuba's own methods."""
    mi = mitsuba()
    T = mi.ScalarTransform4f
    if value is None:
        return T()
    if isinstance(value, (list, tuple)) and value and all(isinstance(s, dict) for s in value):
        out = T()
        for s in value:
            out = out @ _to_transform(s)
        return out
    if isinstance(value, (list, tuple, np.ndarray)):
        m = np.asarray(value, dtype=np.float64).reshape(4, 4)
        return T(m.tolist())
    assert isinstance(value, dict), value
    out = T()
    for name, v in value.items():
        if name == "type":
            continue
        if name == "matrix":
            out = out @ T(np.asarray(v, dtype=np.float64).reshape(4, 4).tolist())
        elif name == "translate":
            out = out.translate([float(x) for x in v])
        elif name == "scale":
            s = np.broadcast_to(np.asarray(v, dtype=np.float64), (3,))
            out = out.scale([float(x) for x in s])
        elif name == "rotate":
            out = out.rotate(axis=[float(x) for x in v.get("axis", [0, 0, 1])], angle=float(v["angle"]))
        elif name == "lookat":
            out = out.look_at(origin=[float(x) for x in v["origin"]], target=[float(x) for x in v["target"]],
                              up=[float(x) for x in v.get("up", [0, 1, 0])])
        else:
            raise ValueError(f"unknown transform step {name!r}")
    return out


# -- scene dict ------------------------------------------------------------------------------
def _spectrum(v):
    if isinstance(v, dict):
        return {"type": "rgb", "value": [float(x) for x in np.broadcast_to(np.asarray(v["value"], float), (3,))]}
    if isinstance(v, (int, float)):
        return float(v)
    return {"type": "rgb", "value": [float(x) for x in v]}


def _texture(v, top, base_dir="."):
    """A texture value (a dict or a ref to a top-level one) for Mitsuba, or None if not a texture."""
    if isinstance(v, dict) and v.get("type") == "ref" and isinstance(top.get(v.get("id")), dict):
        v = top[v["id"]]
    if not (isinstance(v, dict) and v.get("type") in ("bitmap", "checkerboard")):
        return None
    v = copy.deepcopy(v)
    v.pop("id", None)
    if "to_uv" in v:
        v["to_uv"] = _to_transform(v["to_uv"])
    if "filename" in v and not os.path.isabs(v["filename"]):
        v["filename"] = os.path.join(base_dir, v["filename"])
    for k in ("color0", "color1"):
        if k in v:
            v[k] = _spectrum(v[k])
    return v


def _bsdf(v, top, base_dir="."):
    v = copy.deepcopy(v)
    if v["type"] == "ref":
        return _bsdf(top[v["id"]], top, base_dir)
    v.pop("id", None)
    if v["type"] == "twosided":
        return {"type": "twosided", "bsdf": _bsdf(v["bsdf"], top, base_dir)}
    if v["type"] == "blendbsdf":
        kids = {k: _bsdf(x, top, base_dir) for k, x in v.items()
                if isinstance(x, dict) and "type" in x and _texture(x, top) is None}
        w = _texture(v.get("weight"), top, base_dir)
        return {"type": "blendbsdf", "weight": w if w is not None else float(v["weight"]), **kids}
    if v["type"] == "mask":
        inner = next(x for k, x in v.items() if isinstance(x, dict) and "type" in x and _texture(x, top) is None)
        op = _texture(v.get("opacity"), top, base_dir)
        return {"type": "mask", "opacity": op if op is not None else float(v.get("opacity", 0.5)),
                "bsdf": _bsdf(inner, top, base_dir)}
    if v["type"] in ("normalmap", "bumpmap"):
        out = {k: x for k, x in v.items() if k in ("type", "flip_invalid_normals", "use_shadowing_function", "scale")}
        for k, x in v.items():
            t = _texture(x, top, base_dir)
            if t is not None:
                out[k] = t
            elif k == "normalmap":
                out[k] = {"type": "srgb", "color": list(np.broadcast_to(np.asarray(x, float), (3,)))} \
                    if not isinstance(x, dict) else _spectrum(x)
            elif isinstance(x, dict) and "type" in x:
                out[k] = _bsdf(x, top, base_dir)
        return out
    for k in list(v):
        t = _texture(v[k], top, base_dir)
        if t is not None:
            v[k] = t
        elif k in _SPECTRUM_KEYS:
            v[k] = _spectrum(v[k])
    kind = BSDF_PLUGINS.get(v["type"])
    if kind is not None and "distribution" in kind.params and "distribution" not in v:
        v["distribution"] = kind.params["distribution"].default  # Mitsuba defaults to beckmann
    return v


def to_mitsuba(d: dict, base_dir: str = ".") -> dict:
    """Our scene dict -> a dict for ``mi.load_dict`` (see the module docstring)."""
    out = {"type": "scene"}
    for key, v in d.items():
        if key == "type":
            continue
        t = v["type"]
        if t in BSDF_PLUGINS or t in ("twosided", "mask", "normalmap", "bumpmap", "bitmap", "checkerboard"):
            continue  # inlined where referenced
        v = copy.deepcopy(v)
        v.pop("id", None)
        if t in _SHAPES:
            if "to_world" in v:
                v["to_world"] = _to_transform(v["to_world"])
            if "filename" in v and not os.path.isabs(v["filename"]):
                v["filename"] = os.path.join(base_dir, v["filename"])
            if "bsdf" in v:
                v["bsdf"] = _bsdf(v["bsdf"], d, base_dir)
            # else Mitsuba's own default: diffuse 0.5, black on an area light (ours are the same)
            if "emitter" in v:
                rad = v["emitter"]["radiance"]
                t_rad = _texture(rad, d, base_dir)
                v["emitter"] = {"type": "area", "radiance": t_rad if t_rad is not None else _spectrum(rad)}
            if "center" in v:
                v["center"] = [float(x) for x in v["center"]]
        elif t in ("perspective", "thinlens", "orthographic"):
            if "to_world" in v:
                v["to_world"] = _to_transform(v["to_world"])
            film = dict(v.get("film", {"type": "hdrfilm"}))
            # The film's filter stays as given: Mitsuba's default (gaussian) is ours.
            film["pixel_format"] = "rgb"
            film["component_format"] = "float32"
            v["film"] = film
            v["sampler"] = {"type": "independent", "sample_count": int(v.get("sampler", {}).get("sample_count", 4))}
        elif t == "envmap":
            if not os.path.isabs(v["filename"]):
                v["filename"] = os.path.join(base_dir, v["filename"])
            if "to_world" in v:
                v["to_world"] = _to_transform(v["to_world"])
        elif t in ("constant", "point", "directional", "spot"):
            for k in ("radiance", "intensity", "irradiance"):
                if k in v:
                    v[k] = _spectrum(v[k])
            if "to_world" in v:
                v["to_world"] = _to_transform(v["to_world"])
            for k in ("position", "direction"):
                if k in v:
                    v[k] = [float(x) for x in v[k]]
        out[key] = v
    return out


# -- renders ---------------------------------------------------------------------------------
@dataclass
class Side:
    """K independent renders of one renderer: their mean, its variance, and the render time."""

    images: np.ndarray  # (K, H, W, 3)
    seconds: float

    @property
    def mean(self) -> np.ndarray:
        return self.images.mean(axis=0)


@dataclass
class Comparison:
    z_blocks: np.ndarray  # (H/b, W/b, 3)
    z_global: np.ndarray  # (3,)
    mean_ours: np.ndarray  # (3,)
    mean_ref: np.ndarray  # (3,)
    rel_block_noise: float  # median relative standard deviation of a block mean (both sides together)
    info: dict = field(default_factory=dict)

    @property
    def max_abs_z(self) -> float:
        return float(np.max(np.abs(self.z_blocks)))

    @property
    def mean_z2(self) -> float:
        return float(np.mean(self.z_blocks**2))

    def outlier_fraction(self, limit: float = 4.0) -> float:
        return float(np.mean(np.abs(self.z_blocks) > limit))

    @property
    def rel_mean_diff(self) -> np.ndarray:
        return (self.mean_ours - self.mean_ref) / np.maximum(self.mean_ref, 1e-12)

    def summary(self) -> str:
        d = self.rel_mean_diff * 100
        return (f"max|z| {self.max_abs_z:.2f}, blocks |z|>4 {self.outlier_fraction():.3f}, "
                f"mean z^2 {self.mean_z2:.2f}, "
                f"global z {np.array2string(self.z_global, precision=2)}, mean diff "
                f"{d[0]:+.2f} {d[1]:+.2f} {d[2]:+.2f} %, block noise {100 * self.rel_block_noise:.2f} %")


def render_ours(d: dict, spp: int, reps: int, base_dir: str = ".", seed0: int = 0) -> Side:
    scene = load_scene_dict(d, base_dir=base_dir)
    pt = PathTracer(scene, EmbreeTracer(scene))
    pt.warm_up()
    t0 = time.perf_counter()
    imgs = [pt.render(spp, seed=seed0 + 1000 + k).images()["rgb"] for k in range(reps)]
    return Side(np.stack(imgs).astype(np.float64), time.perf_counter() - t0)


def render_mitsuba(d: dict, spp: int, reps: int, base_dir: str = ".", seed0: int = 0) -> Side:
    mi = mitsuba()
    scene = mi.load_dict(to_mitsuba(d, base_dir))
    t0 = time.perf_counter()
    imgs = [np.array(mi.render(scene, spp=spp, seed=seed0 + k)) for k in range(reps)]
    return Side(np.stack(imgs).astype(np.float64), time.perf_counter() - t0)


#: Relative difference below which two noise-free values count as equal (float32 and colour
#: conversion rounding).
REL_FLOOR = 1e-5
#: Difference, relative to the image's mean level, below which two blocks count as equal: a
#: black block next to a lit one gets only the far tail of a wide filter, which Mitsuba's
#: splatting adds to it from every sample (a smooth ~1e-6) and filter sampling from the rare
#: sample that lands there (mostly exactly 0 in all seeds, a variance of 0).
DARK_FLOOR = 1e-4


def _blocks(x: np.ndarray, b: int) -> np.ndarray:
    """(K, H, W, 3) -> (K, H/b, W/b, 3) block means (H, W multiples of b)."""
    k, h, w, c = x.shape
    return x.reshape(k, h // b, b, w // b, b, c).mean(axis=(2, 4))


def compare(ours: Side, ref: Side, block: int = 4) -> Comparison:
    """Block z-scores of the two mean images, each side's variance from its seeds' spread."""
    def stats(s, b):
        x = _blocks(s.images, b) if b else s.images.mean(axis=(1, 2))
        return x.mean(axis=0), x.var(axis=0, ddof=1) / len(x)

    ma, va = stats(ours, block)
    mb, vb = stats(ref, block)
    level = 0.5 * (ma + mb)
    # Noise-free blocks (an environment seen directly) still differ by rounding: Mitsuba's RGB
    # conversion returns 0.8 as 0.79999954. A relative floor of REL_FLOOR covers that.
    sd = np.sqrt(va + vb + (REL_FLOOR * level) ** 2 + (DARK_FLOOR * level.mean(axis=(0, 1))) ** 2)
    diff = ma - mb
    z = np.where(sd > 0, diff / np.where(sd > 0, sd, 1.0), 0.0)
    ga, gva = stats(ours, 0)
    gb, gvb = stats(ref, 0)
    zg = (ga - gb) / np.sqrt(gva + gvb + (REL_FLOOR * 0.5 * (ga + gb)) ** 2 + 1e-300)
    lit = level > 1e-3 * level.max()
    rel = float(np.median(sd[lit] / level[lit])) if lit.any() else 0.0
    return Comparison(z, zg, ga, gb, rel, {"seconds_ours": ours.seconds, "seconds_ref": ref.seconds})


def render_both(d: dict, spp: int, reps: int, base_dir: str = ".", block: int = 4, seed0: int = 0) -> Comparison:
    ours = render_ours(d, spp, reps, base_dir, seed0)
    ref = render_mitsuba(d, spp, reps, base_dir, seed0)
    return compare(ours, ref, block)
