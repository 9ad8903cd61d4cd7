"""Mitsuba 3 XML scene files -> the scene dict the YAML path builds (then loaded the same way).

Read: ``<scene version>``, nested plugins (``type``, ``id``, ``name``), ``<ref id>``,
``<default name value>`` with ``$name`` substitution in every attribute (``defines`` -- the
command line's ``-D name=value`` -- win over defaults, as in Mitsuba), ``<include filename>``
(relative to the including file), ``<transform>`` with ``translate`` / ``rotate`` / ``scale`` /
``matrix`` / ``lookat`` in XML order (each acts after the ones above it), ``<rgb>``,
``<spectrum>`` (a constant; wavelength:value pairs fail with a message), ``<float>``,
``<integer>``, ``<boolean>``, ``<string>``, ``<point>``, ``<vector>``.

Top-level objects are keyed by their ``id`` (else ``<tag>_<n>``), nested ones by their
``name`` (else ``<tag>_<n>``), so a loader error names a dotted key that :func:`line_of` maps
back to the file and line of the element.
"""

from __future__ import annotations

import math
import os
import re
from dataclasses import dataclass, field
from xml.parsers import expat

import numpy as np

from ..errors import ConfigError

PLUGIN_TAGS = ("bsdf", "shape", "emitter", "sensor", "integrator", "sampler", "film", "rfilter", "texture",
               "medium", "phase", "volume")
PROPERTY_TAGS = ("float", "integer", "boolean", "string", "rgb", "spectrum", "point", "vector", "transform", "ref")
TRANSFORM_STEPS = ("translate", "rotate", "scale", "matrix", "lookat")
MAX_INCLUDE_DEPTH = 16

#: Where each dotted key of the dicts read came from: source path -> {key: (file, line)}.
_LINES: dict[str, dict[str, tuple[str, int]]] = {}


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
    def __init__(self, source: str, defines: dict[str, str]):
        self.source = source
        self.defines = dict(defines)
        self.defaults: dict[str, str] = {}
        self.lines: dict[str, tuple[str, int]] = {}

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
                d[key] = self.plugin(c, key)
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

    def plugin(self, node: _Node, key: str) -> dict:
        out: dict = {"type": self.attr(node, "type")}
        allowed = _plugins_of(node.tag)
        if out["type"] not in allowed:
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
                    out[k] = self.plugin(c, f"{key}.{k}")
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

    def prop(self, c: _Node):
        t = c.tag
        if t in ("point", "vector"):
            return self.vec3(c, 0.0)
        if t == "transform":
            return self.transform(c)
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
        self.fail(c, "<spectrum> with wavelength:value pairs is not supported (Mitsuba's RGB variants convert "
                     "it with tabulated CIE and D65 data that this renderer does not ship); give the colour as <rgb>")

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

    return {"shape": L.SHAPE_PLUGINS, "bsdf": tuple(BSDF_PLUGINS) + ("twosided",), "emitter": L.EMITTER_PLUGINS,
            "sensor": L.SENSOR_PLUGINS, "integrator": L.INTEGRATOR_PLUGINS, "sampler": L.SAMPLER_PLUGINS,
            "film": L.FILM_PLUGINS, "rfilter": L.RFILTER_PLUGINS}.get(tag, ())


def _default_up(d: np.ndarray) -> list[float]:
    """The up vector Mitsuba's XML ``<lookat>`` takes when none is given: the first tangent of
    its orthonormal basis around the view direction (the branchless frame of Duff et al. 2017)."""
    n = d / max(np.linalg.norm(d), 1e-300)
    sign = math.copysign(1.0, n[2])
    a = -1.0 / (sign + n[2])
    b = n[0] * n[1] * a
    return [1.0 + sign * n[0] * n[0] * a, sign * b, -sign * n[0]]


def read_xml_scene(path: str, defines: dict[str, str] | None = None) -> dict:
    """The scene dict of Mitsuba 3 XML file ``path`` (``defines``: -D name=value, which win
    over the file's <default>s). Errors name the file and line."""
    r = _Reader(path, defines or {})
    d = r.scene(_parse(path))
    _LINES[os.path.abspath(path)] = r.lines
    return d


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
