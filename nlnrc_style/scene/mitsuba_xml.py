"""Mitsuba 3 XML scene files -> the scene dict the YAML path builds (then loaded the same way).

Read: ``<scene version>``, nested plugins (``type``, ``id``, ``name``), ``<ref id>``,
``<default name value>`` with ``$name`` substitution in every attribute (``defines`` -- the
command line's ``-D name=value`` -- win over defaults, as in Mitsuba), ``<include filename>``
(relative to the including file), ``<transform>`` with ``translate`` / ``rotate`` / ``scale`` /
``matrix`` / ``lookat`` in XML order (each acts after the ones above it), ``<rgb>``,
``<spectrum>`` (a constant, wavelength:value pairs or a ``.spd`` file: converted as Mitsuba's RGB
variants do), ``<float>``,
``<integer>``, ``<boolean>``, ``<string>``, ``<point>``, ``<vector>``.

Top-level objects are keyed by their ``id`` (else ``<tag>_<n>``), nested ones by their
``name`` (else ``<tag>_<n>``), so a loader error names a dotted key that :func:`line_of` maps
back to the file and line of the element.
"""

from __future__ import annotations

import difflib
import math
import os
import re
from dataclasses import dataclass, field
from xml.parsers import expat

import numpy as np

from ..errors import ConfigError
from .images import read_image_linear
from .textures import TEXTURE_PLUGINS

PLUGIN_TAGS = ("bsdf", "shape", "emitter", "sensor", "integrator", "sampler", "film", "rfilter", "texture",
               "medium", "phase", "volume")
PROPERTY_TAGS = ("float", "integer", "boolean", "string", "rgb", "spectrum", "point", "vector", "transform", "ref")
TRANSFORM_STEPS = ("translate", "rotate", "scale", "matrix", "lookat")
MAX_INCLUDE_DEPTH = 16

#: Where each dotted key of the dicts read came from: source path -> {key: (file, line)}.
_LINES: dict[str, dict[str, tuple[str, int]]] = {}
#: Warnings of the scenes read with ``permissive`` (source path -> list; None: strict).
_PERMISSIVE: dict[str, list[str] | None] = {}


@dataclass
class _Node:
    tag: str
    attrs: dict
    line: int
    file: str
    children: list = field(default_factory=list)


def _parse(path: str) -> _Node:
    """The element tree of one XML file, each element with its line number."""
    if not os.path.isfile(path):
        raise ConfigError("file not found", source=path)
    p = expat.ParserCreate()
    stack: list[_Node] = []
    root: list[_Node] = []

    def start(tag, attrs):
        n = _Node(tag, dict(attrs), p.CurrentLineNumber, path)
        (stack[-1].children if stack else root).append(n)
        stack.append(n)

    def end(tag):
        stack.pop()

    p.StartElementHandler, p.EndElementHandler = start, end
    try:
        with open(path, "rb") as f:
            p.ParseFile(f)
    except expat.ExpatError as e:
        raise ConfigError(f"line {e.lineno}: cannot parse XML: {expat.ErrorString(e.code)}", source=path) from None
    return root[0]


class _Reader:
    def __init__(self, source: str, defines: dict[str, str], permissive: bool = False):
        self.source = source
        self.defines = dict(defines)
        self.defaults: dict[str, str] = {}
        self.lines: dict[str, tuple[str, int]] = {}
        self.permissive = permissive
        #: What permissive reading replaced or dropped, one line each (the report's warnings).
        self.warnings: list[str] = []

    def warn(self, node: _Node, what: str) -> None:
        self.warnings.append(f"{os.path.basename(node.file)}: line {node.line}: {what}")

    def fail(self, node: _Node, problem: str):
        raise ConfigError(f"line {node.line}: {problem}", source=node.file)

    # ---- attributes ------------------------------------------------------------------------------
    def attr(self, node: _Node, name: str, required: bool = True) -> str | None:
        if name not in node.attrs:
            if required:
                self.fail(node, f"<{node.tag}> needs the attribute {name!r}")
            return None
        return self.subst(node, node.attrs[name])

    def subst(self, node: _Node, text: str) -> str:
        def one(m):
            k = m.group(1)
            if k in self.defines:
                return self.defines[k]
            if k in self.defaults:
                return self.defaults[k]
            known = ", ".join(sorted(set(self.defines) | set(self.defaults))) or "none"
            self.fail(node, f"${k} is not defined (by <default> or -D {k}=...; defined: {known})")

        return re.sub(r"\$([A-Za-z_][A-Za-z0-9_]*)", one, text)

    def numbers(self, node: _Node, text: str, what: str) -> list[float]:
        parts = [t for t in re.split(r"[,\s]+", text.strip()) if t]
        try:
            vals = [float(t) for t in parts]
        except ValueError:
            self.fail(node, f"{what}: expected numbers, got {text!r}")
        if not all(math.isfinite(v) for v in vals):
            self.fail(node, f"{what}: numbers must be finite, got {text!r}")
        return vals

    def vec3(self, node: _Node, default: float) -> list[float]:
        """A point / vector / step given as ``value="x, y, z"`` or as x, y, z attributes."""
        if "value" in node.attrs:
            v = self.numbers(node, self.attr(node, "value"), "value")
            if len(v) == 1:
                return v * 3
            if len(v) != 3:
                self.fail(node, f"value must have 1 or 3 numbers, got {len(v)}")
            return v
        out = []
        for a in "xyz":
            t = self.attr(node, a, required=False)
            out.append(default if t is None else self.numbers(node, t, a)[0])
        return out

    # ---- the scene -------------------------------------------------------------------------------
    def scene(self, root: _Node, depth: int = 0) -> dict:
        if root.tag != "scene":
            self.fail(root, f"the root element must be <scene>, got <{root.tag}>")
        d: dict = {"type": "scene"}
        self.lines[""] = (root.file, root.line)
        self.body(root, d, depth)
        return d

    def body(self, root: _Node, d: dict, depth: int) -> None:
        counters: dict[str, int] = {}
        for c in root.children:
            if c.tag == "default":
                name, value = self.attr(c, "name"), c.attrs.get("value")
                if value is None:
                    self.fail(c, "<default> needs the attribute 'value'")
                if name not in self.defines:
                    self.defaults.setdefault(name, self.subst(c, value))
            elif c.tag == "include":
                if depth >= MAX_INCLUDE_DEPTH:
                    self.fail(c, f"includes nested deeper than {MAX_INCLUDE_DEPTH} (a cycle?)")
                path = os.path.join(os.path.dirname(os.path.abspath(c.file)), self.attr(c, "filename"))
                if not os.path.isfile(path):
                    self.fail(c, f"<include> file not found: {path}")
                sub = _parse(path)
                if sub.tag != "scene":
                    self.fail(sub, f"an included file's root must be <scene>, got <{sub.tag}>")
                self.body(sub, d, depth + 1)
            elif c.tag in PLUGIN_TAGS:
                key = c.attrs.get("id")
                key = self.subst(c, key) if key is not None else self._auto(c.tag, counters, d)
                if key in d:
                    self.fail(c, f"id {key!r} is used twice")
                v = self.plugin(c, key)
                if v is not None:
                    d[key] = v
            elif c.tag in PROPERTY_TAGS:
                self.fail(c, f"<{c.tag}> directly in <scene>: properties belong to a plugin")
            else:
                self.fail(c, f"unknown element <{c.tag}> (allowed in <scene>: default, include, "
                             f"{', '.join(PLUGIN_TAGS)})")

    @staticmethod
    def _auto(tag: str, counters: dict, d: dict) -> str:
        while True:
            counters[tag] = counters.get(tag, 0) + 1
            key = f"{tag}_{counters[tag]}"
            if key not in d:
                return key

    def plugin(self, node: _Node, key: str):
        """The dict of plugin element ``node`` (permissive: what replaces an unsupported one, a
        property value for a texture, or None to drop it)."""
        out: dict = {"type": self.attr(node, "type")}
        allowed = _plugins_of(node.tag)
        if out["type"] not in allowed:
            if self.permissive:
                return self.substitute(node, key, out["type"], allowed)
            names = ", ".join(allowed) if allowed else f"none: this renderer has no <{node.tag}> plugins"
            self.fail(node, f"unsupported {node.tag} plugin {out['type']!r} (allowed: {names})")
        self.lines[key] = (node.file, node.line)
        counters: dict[str, int] = {}
        for c in node.children:
            name = c.attrs.get("name")
            name = self.subst(c, name) if name is not None else None
            if c.tag in PLUGIN_TAGS or c.tag == "ref":
                k = name or self._auto(c.tag, counters, out)
                if k in out:
                    self.fail(c, f"{k!r} is given twice in <{node.tag} type={out['type']!r}>")
                if c.tag == "ref":
                    out[k] = {"type": "ref", "id": self.attr(c, "id")}
                    self.lines[f"{key}.{k}"] = (c.file, c.line)
                else:
                    v = self.plugin(c, f"{key}.{k}")
                    if v is not None:
                        out[k] = v
                continue
            if c.tag not in PROPERTY_TAGS:
                self.fail(c, f"unknown element <{c.tag}> in <{node.tag}> (allowed: {', '.join(PROPERTY_TAGS)}, "
                             f"{', '.join(PLUGIN_TAGS)})")
            if name is None:
                self.fail(c, f"<{c.tag}> needs the attribute 'name'")
            if name in out:
                self.fail(c, f"{name!r} is given twice in <{node.tag} type={out['type']!r}>")
            out[name] = self.prop(c)
            self.lines[f"{key}.{name}"] = (c.file, c.line)
        return out

    # ---- permissive reading ------------------------------------------------------------------------
    def substitute(self, node: _Node, key: str, t: str, allowed: tuple[str, ...]):
        """The nearest supported stand-in for an unsupported plugin, with a warning."""
        if node.tag == "texture":
            return self.texture_mean(node, t)
        if node.tag in ("integrator", "sampler", "rfilter", "film") or (node.tag == "bsdf" and allowed):
            default = {"integrator": "path", "sampler": "independent", "rfilter": "box", "film": "hdrfilm",
                       "bsdf": "diffuse"}[node.tag]
            close = difflib.get_close_matches(t, allowed, n=1, cutoff=0.75)
            new = close[0] if close else default
            self.warn(node, f"{node.tag} {t!r} replaced by {new!r}")
            return self._with_type(node, key, new)
        self.warn(node, f"{node.tag} {t!r} dropped (no supported stand-in)")
        return None

    def _with_type(self, node: _Node, key: str, new: str, keep: tuple[str, ...] | None = None) -> dict:
        """The plugin read as type ``new`` (only the properties in ``keep`` when given; the
        loader drops any other it does not know, with a warning)."""
        n = _Node(node.tag, {**node.attrs, "type": new}, node.line, node.file,
                  [c for c in node.children if keep is None or c.attrs.get("name") in keep or c.tag == "transform"
                   and "to_world" in keep])
        return self.plugin(n, key)

    def _prop_node(self, node: _Node, name: str) -> _Node | None:
        return next((c for c in node.children if c.attrs.get("name") == name), None)

    def _value_of(self, node: _Node, name: str, default):
        c = self._prop_node(node, name)
        if c is None:
            return default
        if c.tag == "texture":
            return self.texture_mean(c, self.attr(c, "type"))
        if c.tag in PROPERTY_TAGS and c.tag not in ("transform", "ref", "string"):
            return self.prop(c)
        return default

    def _string_of(self, node: _Node, name: str) -> str | None:
        c = self._prop_node(node, name)
        return None if c is None else self.attr(c, "value")

    def texture_mean(self, node: _Node, t: str) -> list[float]:
        """The mean colour of a texture (its stand-in in permissive reading), with a warning."""
        if t == "bitmap":
            raw = str(self._value_of(node, "raw", False)).lower() == "true"
            v = self._image_mean(node, self._string_of(node, "filename"), raw=raw).tolist()
        elif t == "checkerboard":
            c0 = np.broadcast_to(np.asarray(self._value_of(node, "color0", 0.4), float), (3,))
            c1 = np.broadcast_to(np.asarray(self._value_of(node, "color1", 0.2), float), (3,))
            v = ((c0 + c1) / 2).tolist()
        else:
            v = [0.5, 0.5, 0.5]
        self.warn(node, f"texture {t!r} replaced by its mean colour {_fmt3(v)}")
        return v

    def _image_mean(self, node: _Node, filename: str | None, raw: bool) -> np.ndarray:
        """Mean linear RGB (3,) of an image file (EXR as stored; 8-bit images sRGB-decoded
        unless ``raw``); 0.5 grey with a warning when it cannot be read."""
        if filename is None:
            self.warn(node, "no filename: mean colour 0.5 used")
            return np.full(3, 0.5)
        path = os.path.join(os.path.dirname(os.path.abspath(node.file)), filename)
        try:
            img = read_image_linear(path, raw=raw)
        except Exception as e:  # noqa: BLE001 (any unreadable image is the same warning)
            self.warn(node, f"cannot read {filename!r} ({type(e).__name__}): mean colour 0.5 used")
            return np.full(3, 0.5)
        return np.asarray(img, np.float64).reshape(-1, img.shape[-1])[:, :3].mean(axis=0)

    def prop(self, c: _Node):
        t = c.tag
        if t in ("point", "vector"):
            return self.vec3(c, 0.0)
        if t == "transform":
            return self.transform(c)
        if t == "spectrum" and "filename" in c.attrs and "value" not in c.attrs:
            return self.spectrum_file(c)
        value = self.attr(c, "value")
        if t == "float":
            v = self.numbers(c, value, "value")
            if len(v) != 1:
                self.fail(c, f"<float> takes one number, got {value!r}")
            return v[0]
        if t == "integer":
            try:
                return int(value)
            except ValueError:
                self.fail(c, f"<integer> value must be an integer, got {value!r}")
        if t == "boolean":
            v = value.strip().lower()
            if v not in ("true", "false"):
                self.fail(c, f"<boolean> value must be true or false, got {value!r}")
            return v == "true"
        if t == "string":
            return value
        if t == "rgb":
            v = self.numbers(c, value, "value")
            if len(v) not in (1, 3):
                self.fail(c, f"<rgb> takes 1 or 3 numbers, got {len(v)}")
            return v[0] if len(v) == 1 else v
        # spectrum: a constant, or wavelength:value pairs
        if ":" not in value:
            v = self.numbers(c, value, "value")
            if len(v) != 1:
                self.fail(c, f"<spectrum> takes one number or wavelength:value pairs, got {value!r}")
            return v[0]
        lam, val = [], []
        for pair in (p for p in re.split(r"[,\s]+", value.strip()) if p):
            w_, _, v_ = pair.partition(":")
            nums = self.numbers(c, f"{w_} {v_}", "wavelength:value pair")
            if len(nums) != 2:
                self.fail(c, f"<spectrum> pair {pair!r} is not wavelength:value")
            lam.append(nums[0])
            val.append(nums[1])
        if len(lam) < 2 or np.any(np.diff(lam) <= 0):
            self.fail(c, "<spectrum> needs at least two pairs with increasing wavelengths")
        # Converted to RGB by the loader (scene.spectra), which knows the parameter: emitted
        # light without the D65 weight, reflectances clamped to [0, 1], as Mitsuba does.
        return {"type": "spectrum", "value": [[w_, v_] for w_, v_ in zip(lam, val, strict=True)]}

    def spectrum_file(self, c: _Node) -> dict:
        """``<spectrum filename="x.spd">``: a text file of "wavelength value" lines (``#``
        comments), relative to the XML file, as Mitsuba reads it; converted like value pairs."""
        name = self.attr(c, "filename")
        path = os.path.join(os.path.dirname(os.path.abspath(c.file)), name)
        if not name.lower().endswith(".spd"):
            self.fail(c, f"<spectrum> file {name!r}: only text .spd files are read")
        try:
            with open(path, encoding="utf-8") as f:
                lines = f.read().splitlines()
        except OSError as e:
            self.fail(c, f"<spectrum> file {name!r} cannot be read ({e.strerror or type(e).__name__})")
        pairs = []
        for k, line in enumerate(lines, 1):
            text = line.split("#", 1)[0].strip()
            if not text:
                continue
            nums = text.split()
            try:
                if len(nums) != 2:
                    raise ValueError
                pairs.append([float(nums[0]), float(nums[1])])
            except ValueError:
                self.fail(c, f"<spectrum> file {name!r}: line {k} is not 'wavelength value': {line.strip()!r}")
        if len(pairs) < 2 or np.any(np.diff([w for w, _ in pairs]) <= 0):
            self.fail(c, f"<spectrum> file {name!r} needs at least two lines with increasing wavelengths")
        return {"type": "spectrum", "value": pairs}

    def transform(self, node: _Node) -> list:
        steps = []
        for s in node.children:
            if s.tag == "translate":
                steps.append({"translate": self.vec3(s, 0.0)})
            elif s.tag == "scale":
                if "value" in s.attrs:
                    v = self.numbers(s, self.attr(s, "value"), "value")
                    if len(v) not in (1, 3):
                        self.fail(s, f"<scale> value takes 1 or 3 numbers, got {len(v)}")
                    steps.append({"scale": v[0] if len(v) == 1 else v})
                else:
                    steps.append({"scale": self.vec3(s, 1.0)})
            elif s.tag == "rotate":
                angle = self.attr(s, "angle")
                steps.append({"rotate": {"axis": self.vec3(s, 0.0),
                                         "angle": self.numbers(s, angle, "angle")[0]}})
            elif s.tag == "matrix":
                v = self.numbers(s, self.attr(s, "value"), "value")
                if len(v) == 9:
                    m = np.eye(4)
                    m[:3, :3] = np.reshape(v, (3, 3))
                    v = m.ravel().tolist()
                if len(v) != 16:
                    self.fail(s, f"<matrix> takes 9 or 16 numbers, got {len(v)}")
                steps.append({"matrix": [v[i:i + 4] for i in range(0, 16, 4)]})
            elif s.tag == "lookat":
                look = {k: self.numbers(s, self.attr(s, k), k) for k in ("origin", "target")}
                for k, v in look.items():
                    if len(v) != 3:
                        self.fail(s, f"<lookat> {k} needs 3 numbers, got {len(v)}")
                if "up" in s.attrs:
                    look["up"] = self.numbers(s, self.attr(s, "up"), "up")
                else:
                    look["up"] = _default_up(np.subtract(look["target"], look["origin"]))
                steps.append({"lookat": look})
            else:
                self.fail(s, f"unknown transform step <{s.tag}> (allowed: {', '.join(TRANSFORM_STEPS)})")
        # Our step lists compose like Mitsuba's Python chain: the last step acts first.
        return steps[::-1] if steps else [{"matrix": np.eye(4).tolist()}]


def _plugins_of(tag: str) -> tuple[str, ...]:
    """The plugin types the scene loader supports under an XML element ``tag``."""
    from ..bsdfs import BSDF_PLUGINS
    from . import loader as L

    return {"shape": L.SHAPE_PLUGINS, "bsdf": tuple(BSDF_PLUGINS) + L.BSDF_ADAPTERS, "emitter": L.EMITTER_PLUGINS,
            "sensor": L.SENSOR_PLUGINS, "integrator": L.INTEGRATOR_PLUGINS, "sampler": L.SAMPLER_PLUGINS,
            "film": L.FILM_PLUGINS, "rfilter": L.RFILTER_PLUGINS, "texture": TEXTURE_PLUGINS}.get(tag, ())


def _default_up(d: np.ndarray) -> list[float]:
    """The up vector Mitsuba's XML ``<lookat>`` takes when none is given: the first tangent of
    its orthonormal basis around the view direction (the branchless frame of Duff et al. 2017)."""
    n = d / max(np.linalg.norm(d), 1e-300)
    sign = math.copysign(1.0, n[2])
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    return [1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]]


def read_xml_scene(path: str, defines: dict[str, str] | None = None, permissive: bool = False) -> dict:
    """The scene dict of Mitsuba 3 XML file ``path`` (``defines``: -D name=value, which win
    over the file's <default>s). Errors name the file and line. ``permissive``: unsupported
    plugins are replaced by the nearest supported one (or dropped) and parameters the loader
    does not know are dropped, each listed in the scene's warnings (:func:`warnings_of`)."""
    r = _Reader(path, defines or {}, permissive)
    d = r.scene(_parse(path))
    _LINES[os.path.abspath(path)] = r.lines
    _PERMISSIVE[os.path.abspath(path)] = r.warnings if permissive else None
    return d


def warnings_of(source: str) -> list[str] | None:
    """The permissive reading's warnings of the XML scene ``source`` (None: not read
    permissively)."""
    return _PERMISSIVE.get(os.path.abspath(source)) if source else None


def line_of(source: str, key: str | None) -> tuple[str, int] | None:
    """(file, line) of the element behind dotted ``key`` (its longest known prefix) of a scene
    read from ``source`` by :func:`read_xml_scene`; None if not known."""
    lines = _LINES.get(os.path.abspath(source)) if source else None
    if not lines or key is None:
        return None
    k = key
    while True:
        if k in lines:
            return lines[k]
        if "." not in k and "[" not in k:
            return lines.get("")
        k = re.sub(r"(\.[^.\[]*|\[[^\]]*\])$", "", k)


def locate(e: ConfigError) -> ConfigError:
    """``e`` with the file and line of its key when it came from an XML scene."""
    where = line_of(e.source or "", e.key)
    if where is None:
        return e
    return ConfigError(e.problem, e.key, f"{where[0]}: line {where[1]}")


def _fmt3(v) -> str:
    return "(" + ", ".join(f"{float(x):.3g}" for x in np.broadcast_to(np.asarray(v, float), (3,))) + ")"
