"""Typed plugin parameters in Mitsuba's vocabulary, parsed with one-line errors.

A :class:`ParamSpec` says what a parameter may hold; :func:`parse_params` checks a plugin's dict
against its specs, rejects unknown keys (listing the allowed ones), fills defaults and returns
plain Python / numpy values.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError

# Refractive indices by name (Mitsuba's table of named IORs; values at ~589 nm).
NAMED_IOR = {
    "vacuum": 1.0, "helium": 1.000036, "hydrogen": 1.000132, "air": 1.000277,
    "carbon dioxide": 1.00045, "water": 1.3330, "acetone": 1.36, "ethanol": 1.361,
    "carbon tetrachloride": 1.461, "glycerol": 1.4729, "benzene": 1.501, "silicone oil": 1.52045,
    "bromine": 1.661, "water ice": 1.31, "fused quartz": 1.458, "pyrex": 1.470,
    "acrylic glass": 1.49, "polypropylene": 1.49, "bk7": 1.5046, "sodium chloride": 1.544,
    "amber": 1.55, "pet": 1.5750, "diamond": 2.419,
}


@dataclass(frozen=True)
class ParamSpec:
    """One parameter: ``kind`` in {rgb, float, int, bool, str, ior, vec3}, with bounds.

    ``lo_open`` / ``hi_open`` make the bounds strict. ``default=REQUIRED`` means no default."""

    kind: str
    default: Any = None
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple = field(default_factory=tuple)
    doc: str = ""


REQUIRED = object()


def _fmt(v) -> str:
    s = repr(v)
    return s if len(s) < 60 else s[:57] + "..."


def _check_range(x: np.ndarray, spec: ParamSpec, key: str, shown=None) -> None:
    shown = x.tolist() if shown is None else shown
    if not np.all(np.isfinite(x)):
        raise ConfigError(f"must be finite, got {_fmt(shown)}", key)
    if spec.lo is not None:
        bad = x <= spec.lo if spec.lo_open else x < spec.lo
        if np.any(bad):
            op = ">" if spec.lo_open else ">="
            hi = f" and <= {spec.hi}" if spec.hi is not None else ""
            raise ConfigError(f"must be {op} {spec.lo}{hi}, got {_fmt(shown)}", key)
    if spec.hi is not None and np.any(x > spec.hi):
        lo = f">= {spec.lo} and " if spec.lo is not None else ""
        raise ConfigError(f"must be {lo}<= {spec.hi}, got {_fmt(shown)}", key)


#: Parameters that hold emitted light: a spectrum there is converted without the D65 weight
#: (as Mitsuba converts a spectrum inside an emitter).
EMITTED = frozenset({"radiance", "irradiance", "intensity"})


def parse_rgb(value, key: str, bounded: bool = False) -> np.ndarray:
    """A spectrum as Mitsuba writes it: a float, a list of 3, ``{type: rgb, value: ...}``, or
    ``{type: spectrum, value: [[wavelength, value], ...]}`` (at least two pairs, nm increasing),
    converted to linear sRGB as Mitsuba's RGB variants do (:mod:`.spectra`: D65-weighted unless
    the parameter is emitted light, clamped to [0, 1] when ``bounded``, else to >= 0)."""
    if isinstance(value, dict):
        t = value.get("type")
        if t not in ("rgb", "spectrum", "srgb"):
            raise ConfigError(f"unsupported spectrum type {t!r} (allowed: rgb, spectrum, or a plain "
                              "float / list of 3 floats)", key)
        extra = set(value) - {"type", "value"}
        if extra:
            raise ConfigError(f"unknown parameter {sorted(extra)[0]!r} (allowed: type, value)", key)
        if "value" not in value:
            raise ConfigError("missing 'value'", key)
        value = value["value"]
        if t == "spectrum" and isinstance(value, (list, tuple)) and value and isinstance(value[0], (list, tuple)):
            return _spectrum_pairs(value, key, bounded)
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a float or a list of 3 floats, got {_fmt(value)}", key) from None
    if arr.ndim == 0:
        arr = np.full(3, float(arr))
    if arr.shape != (3,):
        raise ConfigError(f"expected a float or a list of 3 floats, got {_fmt(value)}", key)
    return arr


def _spectrum_pairs(pairs, key: str, bounded: bool) -> np.ndarray:
    """Linear sRGB (3,) of wavelength:value pairs (see :func:`parse_rgb`)."""
    from .spectra import spectrum_to_rgb

    try:
        arr = np.asarray(pairs, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"a spectrum's value must be [wavelength, value] pairs, got {_fmt(pairs)}", key) from None
    if arr.ndim != 2 or arr.shape[1] != 2 or len(arr) < 2:
        raise ConfigError(f"a spectrum needs at least two [wavelength, value] pairs, got {_fmt(pairs)}", key)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"a spectrum's pairs must be finite, got {_fmt(pairs)}", key)
    if np.any(np.diff(arr[:, 0]) <= 0):
        raise ConfigError(f"a spectrum's wavelengths must increase, got {_fmt(arr[:, 0].tolist())}", key)
    emitted = str(key).rsplit(".", 1)[-1] in EMITTED
    rgb, _ = spectrum_to_rgb(arr[:, 0], arr[:, 1], d65=not emitted, bounded=bounded and not emitted)
    return rgb


def parse_vec3(value, key: str) -> np.ndarray:
    try:
        arr = np.asarray(value, dtype=np.float64)
    except (TypeError, ValueError):
        raise ConfigError(f"expected a list of 3 floats, got {_fmt(value)}", key) from None
    if arr.shape != (3,):
        raise ConfigError(f"expected a list of 3 floats, got {_fmt(value)}", key)
    if not np.all(np.isfinite(arr)):
        raise ConfigError(f"must be finite, got {_fmt(arr.tolist())}", key)
    return arr


def parse_value(spec: ParamSpec, value, key: str):
    """Parse and check one value against its spec; raise :class:`ConfigError` naming ``key``."""
    k = spec.kind
    if k == "rgb":
        arr = parse_rgb(value, key, bounded=spec.hi is not None and spec.hi <= 1.0)
        _check_range(arr, spec, key)
        return arr
    if k == "vec3":
        return parse_vec3(value, key)
    if k == "bool":
        if not isinstance(value, bool):
            raise ConfigError(f"expected true or false, got {_fmt(value)}", key)
        return value
    if k == "str":
        if not isinstance(value, str):
            raise ConfigError(f"expected a string, got {_fmt(value)}", key)
        if spec.choices and value not in spec.choices:
            raise ConfigError(f"must be one of {', '.join(spec.choices)}, got {value!r}", key)
        return value
    if k == "ior" and isinstance(value, str):
        name = value.lower()
        if name not in NAMED_IOR:
            raise ConfigError(f"unknown IOR name {value!r} (known: {', '.join(sorted(NAMED_IOR))})", key)
        return NAMED_IOR[name]
    if k in ("float", "ior", "int"):
        if isinstance(value, bool) or not isinstance(value, (int, float)):
            raise ConfigError(f"expected a number, got {_fmt(value)}", key)
        if k == "int" and (not float(value).is_integer()):
            raise ConfigError(f"expected an integer, got {_fmt(value)}", key)
        x = float(value)
        if math.isnan(x) or math.isinf(x):
            raise ConfigError(f"must be finite, got {value}", key)
        _check_range(np.array([x]), spec, key, shown=value)
        return int(x) if k == "int" else x
    raise AssertionError(f"unknown spec kind {k}")


def parse_params(specs: dict[str, ParamSpec], d: dict, key: str, plugin: str,
                 passthrough: tuple[str, ...] = ("type", "id")) -> dict:
    """Check a plugin dict: unknown keys fail listing the allowed ones; defaults are filled.

    ``passthrough`` keys (and nested-object keys the caller handles) are skipped here."""
    out = {}
    for name, value in d.items():
        if name in passthrough:
            continue
        if name not in specs:
            allowed = ", ".join(sorted(specs)) or "none"
            raise ConfigError(f"unknown parameter {name!r} of plugin {plugin!r} (allowed: {allowed})",
                              f"{key}.{name}" if key else name)
        out[name] = parse_value(specs[name], value, f"{key}.{name}" if key else name)
    for name, spec in specs.items():
        if name not in out:
            if spec.default is REQUIRED:
                raise ConfigError(f"missing required parameter {name!r} of plugin {plugin!r}", key)
            if spec.default is not None:
                out[name] = spec.default
    return out
