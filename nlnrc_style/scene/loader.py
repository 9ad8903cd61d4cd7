"""Load scenes written in Mitsuba 3's scene-dictionary vocabulary (YAML, JSON or a Python dict),
or Mitsuba 3 XML files (read into the same dict by :mod:`.mitsuba_xml`).

Top-level entries of ``type: scene`` are objects keyed by id: shapes, BSDFs (referenced with
``{type: ref, id: ...}``), emitters, one sensor and one integrator. Unknown plugins or
parameters fail with the dotted key and the allowed names (:class:`~.errors.ConfigError`).
"""

from __future__ import annotations

import copy
import dataclasses
import json
import os
import re
from typing import Any

import numpy as np
import yaml

from ..bsdfs import BSDF_PLUGINS
from ..errors import ConfigError
from ..kernels import texture_kernels as TK
from ..kernels.bsdf_kernels import MASK_SLOT
from . import shapes as shp
from . import textures as tex
from .camera import Camera
from .emitters import AreaEmitter, ConstantEmitter, DirectionalEmitter, EnvmapEmitter, PointEmitter, SpotEmitter
from .images import read_image_linear, read_rgbe  # noqa: F401  (read_rgbe re-exported)
from .mitsuba_xml import line_of, locate, read_xml_scene, warnings_of
from .model import FRAME_DISK, FRAME_MESH, FRAME_SPHERE, IntegratorSettings, MaterialTable, Scene, ShapeInfo
from .params import REQUIRED, ParamSpec, parse_params, parse_rgb, parse_vec3
from .rfilter import parse_rfilter
from .transforms import parse_transform, transform_points

SHAPE_PLUGINS = ("rectangle", "cube", "disk", "sphere") + shp.MESH_FILE_TYPES
EMITTER_PLUGINS = ("area", "constant", "envmap", "point", "directional", "spot")
SENSOR_PLUGINS = ("perspective", "thinlens", "orthographic")
INTEGRATOR_PLUGINS = ("path",)
SAMPLER_PLUGINS = ("independent", "stratified", "multijitter", "orthogonal", "ldsampler")
FILM_PLUGINS = ("hdrfilm",)
RFILTER_PLUGINS = ("box", "gaussian", "tent", "mitchell", "catmullrom", "lanczos")
SHAPE_EMITTER_PLUGINS = ("area",)
#: Plugins that wrap one nested BSDF (a material of their own, the nested BSDF's with their effect).
BSDF_ADAPTERS = ("twosided", "mask", "normalmap", "bumpmap")
BSDF_META = BSDF_ADAPTERS + ("ref",)
# Largest emitted radiance / intensity accepted: path throughputs and 1/pdf factors multiply it,
# and the film is float32 (max 3.4e38), so larger values end as Inf pixels.
MAX_RADIANCE = 1e30

# Shape properties; nested objects (a BSDF, an area emitter) may sit under any key.
_SHAPE_KEYS = {"to_world", "flip_normals", "filename", "face_normals", "center", "radius", "flip_tex_coords"}
_SENSOR_SPECS = {
    "fov": ParamSpec("float", None, lo=0.0, lo_open=True),  # and < 180: checked in sensor()
    "fov_axis": ParamSpec("str", "x", choices=("x", "y", "smaller", "larger", "diagonal")),
    "near_clip": ParamSpec("float", 0.01, lo=0.0, lo_open=True),
    "far_clip": ParamSpec("float", 10000.0, lo=0.0, lo_open=True),
    "focus_distance": ParamSpec("float", None, lo=0.0, lo_open=True),
    "aperture_radius": ParamSpec("float", None, lo=0.0),
    "focal_length": ParamSpec("str", None),
}
_FILM_SPECS = {
    "width": ParamSpec("int", 768, lo=1, hi=16384),
    "height": ParamSpec("int", 576, lo=1, hi=16384),
    "pixel_format": ParamSpec("str", "rgb", choices=("rgb", "rgba", "luminance")),
    "component_format": ParamSpec("str", "float16", choices=("float16", "float32", "uint32")),
    "crop_offset_x": ParamSpec("int", 0, lo=0),
    "crop_offset_y": ParamSpec("int", 0, lo=0),
    "crop_width": ParamSpec("int", None, lo=1),
    "crop_height": ParamSpec("int", None, lo=1),
}
_INTEGRATOR_SPECS = {
    "max_depth": ParamSpec("int", -1, lo=-1),
    "rr_depth": ParamSpec("int", 5, lo=1),
    "hide_emitters": ParamSpec("bool", False),
}


class _UniqueKeyLoader(yaml.SafeLoader):
    """YAML's safe loader, refusing a key given twice in one mapping (PyYAML keeps the last)."""

    def construct_mapping(self, node, deep=False):
        seen: dict[Any, int] = {}
        for k, _ in node.value:
            if k.tag == "tag:yaml.org,2002:merge":  # '<<: *anchor', merged by the base loader
                continue
            key = self.construct_object(k, deep=True)
            line = k.start_mark.line + 1
            try:
                first = seen.get(key)
                seen[key] = line
            except TypeError:  # an unhashable key: the base loader reports it
                continue
            if first is not None:
                where = f"lines {first} and {line}" if first != line else f"line {line} (twice)"
                raise ConfigError(f"duplicate key {key!r} on {where}")
        return super().construct_mapping(node, deep)


def _unique_json_object(pairs):
    out = {}
    for k, v in pairs:
        if k in out:
            raise ConfigError(f"duplicate key {k!r}")
        out[k] = v
    return out


def read_config_file(path: str, defines: dict[str, str] | None = None, permissive: bool = False) -> dict:
    """Read a YAML or JSON file into a dict; errors name the file. A key given twice in one
    mapping is an error (with its line numbers), not silently the last one. A ``.xml`` file is
    a Mitsuba 3 scene (:mod:`.mitsuba_xml`; ``defines`` are its ``-D name=value``, ``permissive``
    replaces what it cannot load, with warnings)."""
    if not os.path.isfile(path):
        raise ConfigError("file not found", source=path)
    if path.lower().endswith(".xml"):
        return read_xml_scene(path, defines, permissive)
    try:
        with open(path, encoding="utf-8") as f:
            text = f.read()
        if path.endswith(".json"):
            data = json.loads(text, object_pairs_hook=_unique_json_object)
        else:
            data = yaml.load(text, Loader=_UniqueKeyLoader)  # noqa: S506 (a SafeLoader subclass)
    except (yaml.YAMLError, json.JSONDecodeError) as e:
        msg = str(e).replace("\n", " ")
        raise ConfigError(f"cannot parse: {msg}", source=path) from None
    except UnicodeDecodeError as e:
        raise ConfigError(f"cannot parse: not UTF-8 text (byte {e.start})", source=path) from None
    except ConfigError as e:
        raise e.with_source(path) from None
    if not isinstance(data, dict):
        raise ConfigError("top level must be a mapping", source=path)
    return data


def set_dotted(d: dict, dotted: str, value: Any, source: str = "--set", create: bool = False) -> None:
    """Set ``d[a][b][c] = value`` for ``dotted = "a.b.c"``; list items as ``a[0].b`` or ``a.0.b``.

    Missing parents fail, unless ``create`` (typed run configs, whose validation then rejects
    unknown keys)."""
    import re

    parts = [p for p in re.split(r"\.|\[(\d+)\]", dotted) if p]
    cur = d
    for i, p in enumerate(parts):
        last = i == len(parts) - 1
        where = dotted if last else ".".join(parts[:i + 1])
        if isinstance(cur, list):
            if not p.isdigit() or int(p) >= len(cur):
                raise ConfigError(f"no item {p!r} in a list of {len(cur)}", dotted, source)
            if last:
                cur[int(p)] = value
                return
            cur = cur[int(p)]
            continue
        if not isinstance(cur, dict):
            raise ConfigError(f"{'.'.join(parts[:i])!r} is not a mapping", dotted, source)
        if last:
            cur[p] = value
            return
        if p not in cur:
            if not create:
                raise ConfigError(f"no such key {where!r} to override", dotted, source)
            cur[p] = {}
        cur = cur[p]


def apply_overrides(d: dict, overrides: dict[str, Any] | None, source: str, create: bool = False) -> dict:
    """Apply dotted ``--set`` overrides to ``d`` in place; errors name ``source``. Returns ``d``."""
    for k, v in (overrides or {}).items():
        try:
            set_dotted(d, k, v, create=create)
        except ConfigError as e:
            raise e.with_source(source) from None
    return d


def _type_of(d: Any, key: str, allowed: tuple[str, ...], what: str) -> str:
    if not isinstance(d, dict):
        raise ConfigError(f"expected a {what} object (a mapping with 'type'), got {d!r}", key)
    t = d.get("type")
    if t is None:
        raise ConfigError(f"missing 'type' (allowed: {', '.join(allowed)})", key)
    if t not in allowed:
        raise ConfigError(f"unknown {what} plugin {t!r} (allowed: {', '.join(allowed)})", key)
    return t


def _nested_objects(d: dict, key: str, plugin: str, kinds: dict[str, tuple[str, ...]], properties=(),
                    usual: dict[str, str] | None = None) -> tuple[dict[str, list[tuple[str, dict]]], dict]:
    """Split a plugin dict into its nested plugin objects and its properties, as Mitsuba does.

    A nested object may sit under any key: its ``type`` says what it is (``myfilm: {type:
    hdrfilm}`` is a sensor's film, ``mybsdf: {type: diffuse}`` a shape's BSDF). ``kinds`` maps
    each kind of nested object to its plugin types; ``properties`` are the parameter names whose
    values may be typed mappings themselves (spectra, transforms) and are left to the caller;
    ``usual`` maps the usual keys (``film``, ``bsdf``, ...) to their kind, so a value there that is
    not an object fails as one. Returns ``({kind: [(key, object), ...]}, properties)``."""
    objs: dict[str, list[tuple[str, dict]]] = {c: [] for c in kinds}
    props = {}
    for k, v in d.items():
        if k in ("type", "id") or k in properties:
            props[k] = v
            continue
        if not (isinstance(v, dict) and "type" in v):
            if usual and k in usual:
                _type_of(v, f"{key}.{k}", kinds[usual[k]], usual[k])  # raises: not an object
            props[k] = v
            continue
        c = next((c for c, types in kinds.items() if v["type"] in types), None)
        if c is None and usual and k in usual:
            _type_of(v, f"{key}.{k}", kinds[usual[k]], usual[k])  # raises: unknown plugin of that kind
        if c is None:
            allowed = "; ".join(f"{c} {', '.join(types)}" for c, types in kinds.items())
            raise ConfigError(f"unknown plugin {v['type']!r} nested in {plugin!r} (allowed here: {allowed})",
                              f"{key}.{k}")
        objs[c].append((k, v))
    return objs, props


# What a top-level key usually names (Mitsuba's dicts name objects freely; these hint the kind).
_TOP_LEVEL_KINDS = (
    (("sensor", "camera"), "sensor", SENSOR_PLUGINS),
    (("integrator",), "integrator", INTEGRATOR_PLUGINS),
    (("light", "emitter", "sky", "env", "lamp", "sun", "spot"), "emitter", ("constant", "envmap", "point",
                                                                           "directional", "spot", "area on a shape")),
    (("bsdf", "material"), "BSDF", tuple(BSDF_PLUGINS) + BSDF_ADAPTERS),
)


def _unknown_top_level(key: str, t) -> str:
    """The message for a top-level object of unknown type: the plugins of the kind its key
    names (``sensor``, ``light``, ...); otherwise the kinds that may stand there and, for a
    name close to a known plugin, that plugin."""
    import difflib

    words_of_key = [w for w in re.split(r"[^a-z]+", str(key).lower()) if w]
    for words, kind, plugins in _TOP_LEVEL_KINDS:
        if any(k.startswith(w) for k in words_of_key for w in words):
            return f"unknown {kind} plugin {t!r} ({kind} plugins: {', '.join(plugins)})"
    known = SHAPE_PLUGINS + ("constant", "envmap", "point", "directional", "spot") + SENSOR_PLUGINS \
        + INTEGRATOR_PLUGINS + tuple(BSDF_PLUGINS) + BSDF_ADAPTERS
    close = difflib.get_close_matches(str(t), known, n=1)
    hint = f"; did you mean {close[0]!r}?" if close else ""
    return (f"unknown plugin {t!r} (a top-level object is a shape, an emitter, the sensor, the integrator or a "
            f"BSDF{hint})")


def _one(objs: dict, kind: str, key: str, plugin: str):
    """The only nested object of ``kind`` as ``(key, object)``, None if there is none."""
    found = objs[kind]
    if len(found) > 1:
        raise ConfigError(f"more than one {kind} in {plugin!r} ({found[0][0]!r} and {found[1][0]!r})",
                          f"{key}.{found[1][0]}")
    return found[0] if found else None


def sensor_child(sensor: dict, kind: str) -> dict:
    """A sensor dict's nested ``film`` or ``sampler``, under whatever key it has (Mitsuba takes
    any); added under ``film`` / ``sampler`` with Mitsuba's default plugin if there is none."""
    types, default = {"film": (FILM_PLUGINS, "hdrfilm"), "sampler": (SAMPLER_PLUGINS, "independent")}[kind]
    for v in sensor.values():
        if isinstance(v, dict) and v.get("type") in types:
            return v
    if kind in sensor:
        return {}  # not an object: the loader reports it
    return sensor.setdefault(kind, {"type": default})


_BARY_UV = np.array([[0.0, 0.0], [1.0, 0.0], [0.0, 1.0]])


class _Builder:
    def __init__(self, d: dict, base_dir: str, permissive: bool = False):
        self.d = d
        self.base_dir = base_dir
        #: A Mitsuba XML scene read with ``--permissive``: what cannot be built gets a stand-in.
        self.permissive = permissive
        self.source = "<dict>"  # set by build()
        self.material_ids: dict[str, int] = {}
        self.material_defs: list[tuple[str, dict, bool]] = []  # (plugin, resolved row, twosided)
        self.material_opacity: list[float] = []  # a mask's opacity (1: no mask)
        self.material_bindings: list[list[tex.Binding]] = []  # the textures of each material
        self.material_masked: list[bool] = []  # inside a mask of opacity < 1 or a textured one
        self.material_perturb: list[int] = []  # a bump or normal map's flags (PFLAG_*), -1: none
        self.textures: dict[int, tex.Texture] = {}  # parsed textures by id() of their dict
        self.material_names: list[str] = []
        self.warnings: list[str] = []

    # -- BSDFs ------------------------------------------------------------------------------
    def bsdf(self, d: Any, key: str, name: str | None = None) -> int:
        t = _type_of(d, key, tuple(BSDF_PLUGINS) + BSDF_META, "BSDF")
        if t == "ref":
            extra = set(d) - {"type", "id"}
            if extra:
                raise ConfigError(f"unknown parameter {sorted(extra)[0]!r} of 'ref' (allowed: id)", key)
            ref = d.get("id")
            if ref not in self.material_ids:
                top = self.d.get(ref) if isinstance(ref, str) else None
                if isinstance(top, dict) and top.get("type") in tuple(BSDF_PLUGINS) + BSDF_ADAPTERS:
                    return self.bsdf(top, ref, ref)
                known = ", ".join(sorted(self.material_ids)) or "none"
                raise ConfigError(f"reference to unknown BSDF id {ref!r} (known: {known})", key)
            return self.material_ids[ref]
        if name is None:
            name = d.get("id", key)
        if name in self.material_ids:
            return self.material_ids[name]
        if t == "mask":
            return self._mask(d, key, name)
        if t in ("normalmap", "bumpmap"):
            return self._perturbed(d, key, name, t)
        if t == "blendbsdf":
            return self._blend(d, key, name, False)
        twosided = False
        inner, inner_key = d, key
        if t == "twosided":
            objs, props = _nested_objects(d, key, "twosided", {"BSDF": tuple(BSDF_PLUGINS) + BSDF_META},
                                          usual={"bsdf": "BSDF"})
            extra = set(props) - {"type", "id"}
            if extra:
                raise ConfigError(f"unknown parameter {sorted(extra)[0]!r} of 'twosided' (allowed: a nested BSDF)",
                                  key)
            if not objs["BSDF"]:
                raise ConfigError("twosided needs a nested BSDF", key)
            if len(objs["BSDF"]) > 1:
                raise ConfigError("twosided with a second (back-side) BSDF is not supported: give one nested BSDF",
                                  f"{key}.{objs['BSDF'][1][0]}")
            ik, inner = objs["BSDF"][0]
            inner_key = f"{key}.{ik}"
            it = _type_of(inner, inner_key, tuple(BSDF_PLUGINS) + BSDF_META, "BSDF")
            if it == "twosided":
                raise ConfigError("a twosided inside a twosided is not supported", inner_key)
            if it in BSDF_META:  # a reference or another adapter: that material, two-sided
                return self._variant(name, self.bsdf(inner, inner_key), twosided=True)
            twosided = True
            t = it
            if t == "blendbsdf":
                return self._blend(inner, inner_key, name, True)
        kind = BSDF_PLUGINS[t]
        inner, textures = self._stand_ins(kind, inner, inner_key, t)
        values = parse_params(kind.params, inner, inner_key, t)
        row = kind.resolve(values, inner_key)
        bindings = [b for p, t_ in textures for b in kind.bindings(p, t_, row)]
        if any(p in kind.aniso_textures for p, _ in textures):
            row["textured_aniso"] = True  # the lobe is anisotropic at some hits: the frame has tangents
        return self._add_material(name, t, row, twosided, bindings=bindings)

    def texture(self, v: dict, key: str) -> tex.Texture | None:
        """The texture a parameter value names (a texture dict or a ``ref`` to a top-level one),
        parsed once per object; None when the value is not a texture."""
        if isinstance(v, dict) and v.get("type") == "ref" and isinstance(self.d.get(v.get("id")), dict) \
                and tex.is_texture(self.d[v["id"]]):
            key, v = v["id"], self.d[v["id"]]
        if not tex.is_texture(v):
            return None
        if id(v) not in self.textures:
            self.textures[id(v)] = tex.parse_texture(v, key, self.base_dir)
        return self.textures[id(v)]

    def _stand_ins(self, kind, d: dict, key: str, plugin: str) -> tuple[dict, list]:
        """Plugin dict ``d`` with each texture-valued parameter replaced by the texture's mean, and
        the (parameter, texture) pairs; a texture where Mitsuba allows none fails naming the
        parameters that take one."""
        out, found = dict(d), []
        for p, v in d.items():
            t = self.texture(v, f"{key}.{p}")
            if t is None:
                continue
            if p not in kind.textured:
                can = ", ".join(kind.textured) or "none"
                raise ConfigError(f"parameter {p!r} of {plugin!r} cannot take a texture (textured parameters: {can})",
                                  f"{key}.{p}")
            out[p] = tex.stand_in(t, kind.params[p], f"{key}.{p}")
            found.append((p, t))
        return out, found

    def _blend(self, d: dict, key: str, name: str, twosided: bool) -> int:
        """A ``blendbsdf`` of two nested BSDFs (materials of their own, see
        :mod:`nlnrc_style.bsdfs.blend`), its weight a constant or a texture."""
        from ..bsdfs.blend import BlendBSDF

        objs, props = _nested_objects(d, key, "blendbsdf", {"BSDF": tuple(BSDF_PLUGINS) + BSDF_META}, ("weight",),
                                      usual={"bsdf": "BSDF"})
        extra = set(props) - {"type", "id", "weight"}
        if extra:
            raise ConfigError(f"unknown parameter {sorted(extra)[0]!r} of 'blendbsdf' (allowed: weight, two nested "
                              "BSDFs)", f"{key}.{sorted(extra)[0]}")
        if len(objs["BSDF"]) != 2:
            raise ConfigError(f"blendbsdf needs exactly two nested BSDFs, got {len(objs['BSDF'])}", key)
        body = {k: v for k, v in props.items() if k != "id"}
        w_tex = self.texture(body.get("weight"), f"{key}.weight")
        if w_tex is not None:
            body["weight"] = tex.stand_in(w_tex, BlendBSDF.params["weight"], f"{key}.weight")
        vals = parse_params(BlendBSDF.params, body, key, "blendbsdf")
        children, sides, ids, problem = [], [], [], None
        for k, child in objs["BSDF"]:
            ck = f"{key}.{k}"
            idx = self.bsdf(child, ck)
            ids.append(idx)
            plugin, row, two = self.material_defs[idx]
            if plugin == "blendbsdf":
                problem = problem or ("a blendbsdf inside a blendbsdf is not supported", ck)
            elif self.material_perturb[idx] >= 0:
                problem = problem or ("a bump or normal map inside a blendbsdf is not supported (put the map around "
                                      "the blend)", ck)
            elif self.material_opacity[idx] < 1.0 or self.material_masked[idx]:
                problem = problem or ("a mask inside a blendbsdf is not supported (put the mask around the blend)",
                                      ck)
            kind = BSDF_PLUGINS[plugin]
            children.append((kind.code, idx, row, kind))
            sides.append(two)
        if problem is None and sides[0] != sides[1]:
            problem = ("the nested BSDFs of a blendbsdf must both be twosided or neither", key)
        if problem is not None:
            if not self.permissive:
                raise ConfigError(*problem)
            # Permissive: the first nested BSDF stands in for the blend (as before blends were built).
            where = line_of(self.source, key)
            self.warnings.append((f"{os.path.basename(where[0])}: line {where[1]}: " if where else "")
                                 + f"{key}: blendbsdf replaced by its first nested BSDF ({problem[0]})")
            idx = ids[0]
            return self._variant(name, idx, twosided=twosided or self.material_defs[idx][2])
        row = BlendBSDF.resolve_blend(vals["weight"], children)
        bindings = [] if w_tex is None else BlendBSDF.bindings("weight", w_tex, row)
        # A textured nested BSDF: its textures write the k-th extra row of the blend's hit.
        bindings += [dataclasses.replace(b, sub=k + 1) for k, idx in enumerate(ids)
                     for b in self.material_bindings[idx]]
        return self._add_material(name, "blendbsdf", row, twosided or sides[0], bindings=bindings)

    def _mask(self, d: dict, key: str, name: str) -> int:
        """A ``mask`` of constant opacity around one nested BSDF (Mitsuba's): a material of its
        own, the nested BSDF's with the opacity."""
        objs, props = _nested_objects(d, key, "mask", {"BSDF": tuple(BSDF_PLUGINS) + BSDF_META}, ("opacity",),
                                      usual={"bsdf": "BSDF"})
        extra = set(props) - {"type", "id", "opacity"}
        if extra:
            raise ConfigError(f"unknown parameter {sorted(extra)[0]!r} of 'mask' (allowed: opacity, a nested BSDF)",
                              key)
        if len(objs["BSDF"]) != 1:
            raise ConfigError("mask needs exactly one nested BSDF", key)
        spec = ParamSpec("float", 0.5, lo=0.0, hi=1.0)
        body = {k: v for k, v in props.items() if k != "id"}
        op_tex = self.texture(body.get("opacity"), f"{key}.opacity")
        if op_tex is not None:
            body["opacity"] = tex.stand_in(op_tex, spec, f"{key}.opacity")
        vals = parse_params({"opacity": spec}, body, key, "mask")
        ik, inner = objs["BSDF"][0]
        idx = self.bsdf(inner, f"{key}.{ik}")
        if self.material_opacity[idx] < 1.0 or self.material_masked[idx]:
            raise ConfigError("a mask inside a mask is not supported", f"{key}.{ik}")
        bindings = list(self.material_bindings[idx])
        if op_tex is not None:
            bindings.append(tex.Binding(op_tex, MASK_SLOT, 1))
        return self._variant(name, idx, opacity=vals["opacity"], bindings=bindings,
                             masked=vals["opacity"] < 1.0 or op_tex is not None)

    def _perturbed(self, d: dict, key: str, name: str, t: str) -> int:
        """A ``normalmap`` (its ``normalmap`` a texture or a constant colour) or a ``bumpmap`` (a
        nested bitmap of heights, times ``scale``) around one nested BSDF, as Mitsuba 3.9's: a
        material of its own, the nested BSDF's under the perturbed shading frame
        (kernels.bsdf_kernels, PERTURBED)."""
        from ..kernels import bsdf_kernels as BK

        normal = t == "normalmap"
        kinds = {"BSDF": tuple(BSDF_PLUGINS) + BSDF_META}
        if not normal:
            kinds["texture"] = tex.TEXTURE_PLUGINS
        # A reference to a top-level texture (the heights) is a texture, not a nested BSDF.
        tex_refs = [(k, v) for k, v in d.items() if isinstance(v, dict) and v.get("type") == "ref"
                    and tex.is_texture(self.d.get(v.get("id"))) and not (normal and k == "normalmap")]
        objs, props = _nested_objects({k: v for k, v in d.items() if (k, v) not in tex_refs}, key, t, kinds,
                                      ("normalmap",) if normal else (), usual={"bsdf": "BSDF"})
        if not normal:
            objs["texture"] += tex_refs
        elif tex_refs:
            raise ConfigError(f"a normalmap takes its texture as the parameter 'normalmap', not as "
                              f"{tex_refs[0][0]!r}", f"{key}.{tex_refs[0][0]}")
        allowed = {"flip_invalid_normals", "use_shadowing_function"} | ({"normalmap"} if normal else {"scale"})
        extra = set(props) - {"type", "id"} - allowed
        if extra:
            what = "a nested BSDF" if normal else "a nested texture and a nested BSDF"
            raise ConfigError(f"unknown parameter {sorted(extra)[0]!r} of {t!r} (allowed: "
                              f"{', '.join(sorted(allowed))}, {what})", f"{key}.{sorted(extra)[0]}")
        if len(objs["BSDF"]) != 1:
            raise ConfigError(f"{t} needs exactly one nested BSDF, got {len(objs['BSDF'])}", key)
        specs = {"flip_invalid_normals": ParamSpec("bool", True), "use_shadowing_function": ParamSpec("bool", True)}
        if not normal:
            specs["scale"] = ParamSpec("float", 1.0)
        body = {k: v for k, v in props.items() if k in specs}
        vals = parse_params(specs, body, key, t)
        flags = (BK.PFLAG_FLIP if vals["flip_invalid_normals"] else 0) \
            | (BK.PFLAG_SHADOW if vals["use_shadowing_function"] else 0)
        if normal:
            if "normalmap" not in props:
                raise ConfigError("normalmap needs its 'normalmap' (a texture of normals, or a colour)", key)
            nk = f"{key}.normalmap"
            m_tex = self.texture(props["normalmap"], nk)
            if m_tex is None:  # a constant normal
                rgb = parse_params({"normalmap": ParamSpec("rgb", REQUIRED)}, {"normalmap": props["normalmap"]},
                                   key, t)["normalmap"]
                m_tex = tex.constant_texture(rgb, nk)
            binding = tex.Binding(m_tex, BK.PN_SLOT, 3, TK.MODE_NORMAL)
        else:
            if len(objs["texture"]) != 1:
                raise ConfigError(f"bumpmap needs exactly one nested texture (its heights), got "
                                  f"{len(objs['texture'])}", key)
            tk, tv = objs["texture"][0]
            h_tex = self.texture(tv, f"{key}.{tk}")
            if h_tex.kind != TK.TEX_BITMAP:
                raise ConfigError("the heights of a bumpmap must be a bitmap (Mitsuba has no gradient of a "
                                  "checkerboard)", f"{key}.{tk}")
            binding = tex.Binding(h_tex, BK.PN_SLOT, 1, TK.MODE_GRAD, vals["scale"])
            flags |= BK.PFLAG_BUMP
        ik, inner = objs["BSDF"][0]
        ikey = f"{key}.{ik}"
        idx = self.bsdf(inner, ikey)
        if self.material_perturb[idx] >= 0:
            raise ConfigError(f"a bump or normal map inside a {t} is not supported", ikey)
        if self.material_defs[idx][2]:  # the nested material is twosided: the twosided is inside the map
            flags |= BK.PFLAG_TWOSIDED_IN
        return self._variant(name, idx, bindings=[*self.material_bindings[idx], binding], perturb=flags)

    def _variant(self, name: str, idx: int, **changes) -> int:
        """A new material ``name``: material idx with some of ``_add_material``'s arguments changed."""
        plugin, row, twosided = self.material_defs[idx]
        args = {"twosided": twosided, "opacity": self.material_opacity[idx], "bindings": self.material_bindings[idx],
                "masked": self.material_masked[idx], "perturb": self.material_perturb[idx], **changes}
        return self._add_material(name, plugin, row, **args)

    def _add_material(self, name, plugin, row, twosided, opacity: float = 1.0, bindings=(), masked=False,
                      perturb: int = -1) -> int:
        idx = len(self.material_defs)
        self.material_defs.append((plugin, row, twosided))
        self.material_bindings.append(list(bindings))
        self.material_masked.append(bool(masked))
        self.material_perturb.append(int(perturb))
        self.material_opacity.append(float(opacity))
        self.material_names.append(name)
        self.material_ids[name] = idx
        return idx

    def default_material(self, emitter: bool = False) -> int:
        """The material of a shape given no BSDF, as Mitsuba 3's: a diffuse of reflectance 0.5, but
        a black one on an area light (checked against Mitsuba's ``shape.bsdf()``)."""
        name = "__default_emitter" if emitter else "__default_diffuse"
        if name not in self.material_ids:
            self.bsdf({"type": "diffuse", "reflectance": 0.0} if emitter else {"type": "diffuse"}, name)
        return self.material_ids[name]

    def material_table(self) -> MaterialTable:
        kinds, mat_kind, mat_row = [], [], []
        order = sorted({p for p, _, _ in self.material_defs}, key=list(BSDF_PLUGINS).index)
        rows: dict[str, list] = {p: [] for p in order}
        for plugin, row, _ in self.material_defs:
            mat_kind.append(order.index(plugin))
            mat_row.append(len(rows[plugin]))
            rows[plugin].append(row)
        kinds = [BSDF_PLUGINS[p](rows[p]) for p in order]
        return MaterialTable(kinds, np.array(mat_kind, dtype=np.int64), np.array(mat_row, dtype=np.int64),
                             np.array([ts for _, _, ts in self.material_defs], dtype=bool),
                             list(self.material_names), np.array(self.material_opacity, dtype=np.float64),
                             [list(b) for b in self.material_bindings], np.array(self.material_masked, dtype=bool),
                             np.array(self.material_perturb, dtype=np.int64))

    # -- shapes -----------------------------------------------------------------------------
    def shape_mesh(self, d: dict, key: str, t: str) -> tuple[shp.TriMesh, bool, tuple, tuple]:
        """The shape's world mesh, its flip_normals, its tangent rule (kind, origin, axis):
        FRAME_MESH (per-face dp/du), FRAME_SPHERE (dp/du = axis x (p - origin), Mitsuba's
        longitude direction) or FRAME_DISK (radial, p - origin), and its texture-coordinate rule
        (kind, world-to-object map (12,)) of kernels.texture_kernels (UV_MESH: the mesh's own)."""
        for k in d:
            if k not in _SHAPE_KEYS and k not in ("type", "id"):
                allowed = {"sphere": "center, radius", "rectangle": "", "cube": "", "disk": ""}.get(
                    t, "filename, face_normals")
                common = "to_world, flip_normals, bsdf, emitter"
                raise ConfigError(f"unknown parameter {k!r} of plugin {t!r} (allowed: {common}"
                                  f"{', ' + allowed if allowed else ''})", f"{key}.{k}")
        m = parse_transform(d.get("to_world"), key + ".to_world")
        frame = (FRAME_MESH, np.zeros(3), np.zeros(3))
        uvmap = (TK.UV_MESH, np.zeros(12))
        if t in shp.MESH_FILE_TYPES:
            fn = d.get("filename")
            if not isinstance(fn, str):
                raise ConfigError(f"plugin {t!r} needs a 'filename'", key)
            path = fn if os.path.isabs(fn) else os.path.join(self.base_dir, fn)
            local = shp.load_mesh_file(path, key + ".filename")
            if d.get("face_normals", False) is True:
                local.N = None
            mesh = shp.to_world(local, m, key)
        elif t == "sphere":
            center = parse_vec3(d.get("center", [0, 0, 0]), key + ".center")
            radius = d.get("radius", 1.0)
            if isinstance(radius, bool) or not isinstance(radius, (int, float)) or not radius > 0 \
                    or not np.isfinite(radius):
                raise ConfigError(f"must be > 0, got {radius!r}", key + ".radius")
            lin = m[:3, :3]
            sv = np.linalg.svd(lin, compute_uv=False)
            if sv[0] - sv[-1] > 1e-6 * sv[0] or sv[-1] == 0.0:
                raise ConfigError("sphere to_world must be a similarity (uniform scale)", key + ".to_world")
            c_world = transform_points(m, center[None])[0]
            r_world = float(radius) * float(sv[0])
            V, F = shp.icosphere()
            mesh = shp.TriMesh(V * r_world + c_world, F, V.copy(), (c_world, r_world))
            axis = m[:3, :3] @ np.array([0.0, 0.0, 1.0])
            frame = (FRAME_SPHERE, c_world, axis / np.linalg.norm(axis))
            obj = m @ np.array([[radius, 0, 0, center[0]], [0, radius, 0, center[1]], [0, 0, radius, center[2]],
                                [0, 0, 0, 1.0]])
            uvmap = (TK.UV_SPHERE, np.linalg.inv(obj)[:3].reshape(-1))
        else:
            local = {"rectangle": shp.rectangle, "cube": shp.cube, "disk": shp.disk}[t]()
            mesh = shp.to_world(local, m, key)
            if t == "disk":
                frame = (FRAME_DISK, transform_points(m, np.zeros((1, 3)))[0], np.zeros(3))
                uvmap = (TK.UV_DISK, np.linalg.inv(m)[:3].reshape(-1))
        flip = d.get("flip_normals", False)
        if not isinstance(flip, bool):
            raise ConfigError(f"expected true or false, got {flip!r}", key + ".flip_normals")
        if flip:
            mesh = shp.flip(mesh)
        return mesh, flip, frame, uvmap

    # -- everything -------------------------------------------------------------------------
    def build(self, source: str) -> Scene:
        self.source = source
        d = self.d
        if d.get("type") != "scene":
            raise ConfigError(f"top-level 'type' must be 'scene', got {d.get('type')!r}", "type")
        # Top-level BSDFs first, so references resolve in any order.
        for k, v in d.items():
            if isinstance(v, dict) and v.get("type") in tuple(BSDF_PLUGINS) + BSDF_ADAPTERS:
                self.bsdf(v, k, v.get("id", k))
        sensor_key = integrator_key = None
        shapes_in, emitters, env = [], [], None
        for k, v in d.items():
            if k == "type":
                continue
            if not isinstance(v, dict) or "type" not in v:
                raise ConfigError("expected a plugin object with a 'type'", k)
            t = v["type"]
            if t in tuple(BSDF_PLUGINS) + BSDF_ADAPTERS + tex.TEXTURE_PLUGINS:
                continue  # BSDFs are built above, textures where a BSDF references them
            if t in SENSOR_PLUGINS:
                if sensor_key is not None:
                    raise ConfigError(f"more than one sensor ({sensor_key!r} and {k!r})", k)
                sensor_key = k
            elif t in INTEGRATOR_PLUGINS:
                if integrator_key is not None:
                    raise ConfigError(f"more than one integrator ({integrator_key!r} and {k!r})", k)
                integrator_key = k
            elif t in SHAPE_PLUGINS:
                shapes_in.append(k)
            elif t in ("constant", "envmap", "point", "directional", "spot"):
                emitters.append(k)
            else:
                raise ConfigError(_unknown_top_level(k, t), k + ".type")
        if sensor_key is None:
            raise ConfigError("scene has no sensor (add a 'perspective' or 'thinlens' object)", "sensor")
        if not shapes_in:
            raise ConfigError("scene has no shapes", "type")

        emitter_objs: list = []
        infos, tri_p, tri_n, sphere_flags, tri_shape, tri_uv, tri_t = [], [], [], [], [], [], []
        dropped = 0
        n_tri = 0
        for si, k in enumerate(shapes_in):
            t = d[k]["type"]
            objs, v = _nested_objects(d[k], k, t, {"BSDF": tuple(BSDF_PLUGINS) + BSDF_META,
                                                   "emitter": SHAPE_EMITTER_PLUGINS}, _SHAPE_KEYS,
                                      {"bsdf": "BSDF", "emitter": "emitter"})
            bsdf, emitter = _one(objs, "BSDF", k, t), _one(objs, "emitter", k, t)
            mesh, flip, frame, uvmap = self.shape_mesh(v, k, t)
            mesh, nd = shp.clean(mesh, k)
            dropped += nd
            mat = self.bsdf(bsdf[1], f"{k}.{bsdf[0]}") if bsdf else self.default_material(emitter is not None)
            p = mesh.V[mesh.F]
            ng = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
            area = 0.5 * np.linalg.norm(ng, axis=1)
            ng = ng / (2.0 * area)[:, None]
            if mesh.N is not None:
                nv = mesh.N[mesh.F]
                bad = ~np.all(np.isfinite(nv), axis=(1, 2)) | np.any(np.linalg.norm(nv, axis=2) < 0.5, axis=1)
                nv = np.where(bad[:, None, None], ng[:, None, :], nv)
            else:
                nv = np.repeat(ng[:, None, :], 3, axis=1)
            em_idx = -1
            if emitter:
                ek, e = f"{k}.{emitter[0]}", emitter[1]
                et = e["type"]
                spec = ParamSpec("rgb", REQUIRED, lo=0.0, hi=MAX_RADIANCE)
                e_tex = self.texture(e.get("radiance"), f"{ek}.radiance")
                if e_tex is not None:  # Mitsuba's textured radiance, looked up at the point's uv
                    e = {**e, "radiance": tex.stand_in(e_tex, spec, f"{ek}.radiance")}
                vals = parse_params({"radiance": spec}, e, ek, et)
                cdf = np.cumsum(area)
                em_idx = len(emitter_objs)
                emitter_objs.append(AreaEmitter(si, vals["radiance"], np.arange(n_tri, n_tri + len(area)),
                                                cdf, float(cdf[-1]), texture=e_tex))
            infos.append(ShapeInfo(k, t, mat, em_idx, n_tri, len(area), mesh.sphere, flip, frame, uvmap))
            tri_t.append(mesh.T if mesh.T is not None else shp.face_tangents(mesh.V, mesh.F, mesh.UV))
            tri_p.append(p)
            tri_n.append(nv)
            # Without texture coordinates a triangle's uv is the barycentric (b1, b2), as in Mitsuba.
            tri_uv.append(mesh.UV[mesh.F] if mesh.UV is not None else np.broadcast_to(_BARY_UV, (len(area), 3, 2)))
            sphere_flags.append(np.full(len(area), mesh.sphere is not None))
            tri_shape.append(np.full(len(area), si, dtype=np.int32))
            n_tri += len(area)

        for k in emitters:
            v = d[k]
            t = v["type"]
            if t == "constant":
                vals = parse_params({"radiance": ParamSpec("rgb", np.ones(3), lo=0.0, hi=MAX_RADIANCE)}, v, k, t)
                if env is not None:
                    raise ConfigError("only one environment emitter (constant or envmap) is supported", k)
                env = ConstantEmitter(vals["radiance"])
                emitter_objs.append(env)
            elif t == "envmap":
                vals = parse_params({"filename": ParamSpec("str", REQUIRED),
                                     "scale": ParamSpec("float", 1.0, lo=0.0, hi=MAX_RADIANCE)},
                                    {x: y for x, y in v.items() if x != "to_world"}, k, t)
                if env is not None:
                    raise ConfigError("only one environment emitter (constant or envmap) is supported", k)
                path = vals["filename"] if os.path.isabs(vals["filename"]) else os.path.join(self.base_dir,
                                                                                           vals["filename"])
                env = EnvmapEmitter.build(read_environment(path, k + ".filename"),
                                          parse_transform(v.get("to_world"), k + ".to_world"), vals["scale"],
                                          vals["filename"])
                emitter_objs.append(env)
            elif t == "directional":
                vals = parse_params({"irradiance": ParamSpec("rgb", np.ones(3), lo=0.0, hi=MAX_RADIANCE),
                                     "direction": ParamSpec("vec3", None)}, {x: y for x, y in v.items()
                                                                             if x != "to_world"}, k, t)
                # Mitsuba: without a direction, the to_world image of +z
                dv = _given_or_to_world(vals, v, k, "direction", lambda m: m[:3, :3] @ np.array([0.0, 0.0, 1.0]))
                n = float(np.linalg.norm(dv))
                if not n > 0.0:
                    raise ConfigError("the direction must not be zero", k + (".direction" if "direction" in vals
                                                                               else ".to_world"))
                emitter_objs.append(DirectionalEmitter(np.asarray(dv, np.float64) / n, vals["irradiance"]))
            elif t == "spot":
                vals = parse_params({"intensity": ParamSpec("rgb", np.ones(3), lo=0.0, hi=MAX_RADIANCE),
                                     "cutoff_angle": ParamSpec("float", 20.0, lo=0.0, hi=90.0, lo_open=True),
                                     "beam_width": ParamSpec("float", None, lo=0.0)},
                                    {x: y for x, y in v.items() if x != "to_world"}, k, t)
                cutoff = vals["cutoff_angle"]
                beam = vals.get("beam_width")
                beam = cutoff * 0.75 if beam is None else beam
                if not beam < cutoff:
                    raise ConfigError(f"beam_width ({beam}) must be smaller than cutoff_angle ({cutoff})",
                                      k + ".beam_width")
                m4 = parse_transform(v.get("to_world"), k + ".to_world")
                axis = m4[:3, :3] @ np.array([0.0, 0.0, 1.0])
                if not np.linalg.norm(axis) > 0.0:
                    raise ConfigError("to_world maps the spot's axis (+z) to zero", k + ".to_world")
                emitter_objs.append(SpotEmitter(m4[:3, 3].copy(), axis / np.linalg.norm(axis), vals["intensity"],
                                                np.radians(cutoff), np.radians(beam)))
            else:
                vals = parse_params({"intensity": ParamSpec("rgb", np.ones(3), lo=0.0, hi=MAX_RADIANCE),
                                     "position": ParamSpec("vec3", None)}, {x: y for x, y in v.items()
                                                                            if x != "to_world"}, k, t)
                pos = _given_or_to_world(vals, v, k, "position", lambda m: m[:3, 3])
                emitter_objs.append(PointEmitter(np.asarray(pos, dtype=np.float64), vals["intensity"]))

        camera, spp = self.sensor(d[sensor_key], sensor_key)
        if integrator_key is not None:
            iv = parse_params(_INTEGRATOR_SPECS, d[integrator_key], integrator_key, "path")
            integ = IntegratorSettings(iv["max_depth"], iv["rr_depth"], iv["hide_emitters"])
        else:
            integ = IntegratorSettings()
        if not emitter_objs:
            self.warnings.append("scene has no emitters: the image will be black")
        return Scene(source=source, scene_dict=d, shapes=infos, tri_p=np.concatenate(tri_p),
                     tri_n=np.concatenate(tri_n), tri_ng=None, tri_area=None,
                     tri_shape=np.concatenate(tri_shape), tri_sphere=np.concatenate(sphere_flags),
                     materials=self.material_table(), emitters=emitter_objs, env=env, camera=camera,
                     integrator=integ, spp=spp, warnings=self.warnings, dropped_triangles=dropped,
                     tri_uv=np.concatenate(tri_uv), tri_dpdu=np.concatenate(tri_t))

    def sensor(self, v: dict, key: str) -> tuple[Camera, int]:
        t = v["type"]
        # Film and sampler are found by their type, under any key (Mitsuba's dicts name them freely).
        objs, props = _nested_objects(v, key, t, {"film": FILM_PLUGINS, "sampler": SAMPLER_PLUGINS},
                                      set(_SENSOR_SPECS) | {"to_world"}, {"film": "film", "sampler": "sampler"})
        body = {x: y for x, y in props.items() if x != "to_world"}
        vals = parse_params(_SENSOR_SPECS, body, key, t)
        if t == "orthographic":
            for p in ("fov", "fov_axis", "focal_length", "aperture_radius", "focus_distance"):
                if p in body:
                    raise ConfigError(f"unknown parameter {p!r} of plugin 'orthographic' (allowed: near_clip, "
                                      "far_clip, to_world; the view is to_world's [-1, 1] x [-1/aspect, 1/aspect])",
                                      f"{key}.{p}")
        if "focal_length" in vals:
            raise ConfigError("focal_length is not supported; give 'fov' in degrees", key + ".focal_length")
        to_world = parse_transform(v.get("to_world"), key + ".to_world")
        fk, film = _one(objs, "film", key, t) or ("film", {"type": "hdrfilm"})
        fkey = f"{key}.{fk}"
        fobjs, fbody = _nested_objects(film, fkey, film["type"], {"reconstruction filter": RFILTER_PLUGINS},
                                       set(_FILM_SPECS), {"rfilter": "reconstruction filter"})
        fvals = parse_params(_FILM_SPECS, fbody, fkey, film["type"])
        rk, rf = _one(fobjs, "reconstruction filter", fkey, film["type"]) or ("rfilter", {"type": "gaussian"})
        rfilter = parse_rfilter(rf, f"{fkey}.{rk}", self.warnings)
        sk, sampler = _one(objs, "sampler", key, t) or ("sampler", {"type": "independent"})
        svals = parse_params({"sample_count": ParamSpec("int", 4, lo=1), "seed": ParamSpec("int", None)},
                             sampler, f"{key}.{sk}", sampler["type"])
        w, h = fvals["width"], fvals["height"]
        fov = vals.get("fov")
        if fov is not None and fov >= 180.0:  # tan(fov / 2) is infinite: every pixel sees one point
            raise ConfigError(f"must be > 0.0 and < 180.0 (a perspective camera's field of view), got {fov:g}",
                              key + ".fov")
        if fov is None:  # Mitsuba's default: 50 mm lens on 36 x 24 mm film, measured on the diagonal
            diag = np.hypot(36.0, 24.0)
            fov = float(np.degrees(2.0 * np.arctan(diag / (2.0 * 50.0))))
            vals["fov_axis"] = "diagonal"
        aperture = 0.0
        far = vals["far_clip"]
        if vals["near_clip"] >= far:
            raise ConfigError(f"near_clip ({vals['near_clip']}) must be < far_clip ({far})", key + ".near_clip")
        focus = vals.get("focus_distance", far)
        if t == "thinlens":
            if "aperture_radius" not in vals:
                raise ConfigError("thinlens needs 'aperture_radius'", key)
            aperture = vals["aperture_radius"]
        elif "aperture_radius" in vals:
            raise ConfigError("unknown parameter 'aperture_radius' of plugin 'perspective' (use thinlens)",
                              key + ".aperture_radius")
        crop = None
        cw, ch = fvals.get("crop_width", w), fvals.get("crop_height", h)
        cx, cy = fvals["crop_offset_x"], fvals["crop_offset_y"]
        for name, off, size, full in (("x", cx, cw, w), ("y", cy, ch, h)):
            if off + size > full:
                what = "width" if name == "x" else "height"
                raise ConfigError(f"the crop window ({what} {size} from {off}) leaves the film ({what} {full})",
                                  f"{fkey}.crop_{what}" if f"crop_{what}" in fvals else f"{fkey}.crop_offset_{name}")
        if (cx, cy, cw, ch) != (0, 0, w, h):
            crop = (cx, cy, cw, ch)
        cam = Camera(to_world, w, h, fov, vals["fov_axis"], vals["near_clip"], far, aperture, focus,
                     ortho=t == "orthographic", crop=crop, rfilter=rfilter)
        return cam, svals["sample_count"]


def _given_or_to_world(vals: dict, v: dict, key: str, name: str, from_matrix) -> np.ndarray:
    """An emitter's parameter ``name`` as given, else ``from_matrix`` of its to_world (4x4);
    giving both is an error."""
    if name in vals and "to_world" in v:
        raise ConfigError(f"give either {name!r} or 'to_world', not both", key)
    if name in vals:
        return vals[name]
    return from_matrix(parse_transform(v.get("to_world"), key + ".to_world"))


def read_environment(path: str, key: str) -> np.ndarray:
    """Linear RGB (H, W, 3) of an environment map (:func:`.images.read_image_linear`: EXR,
    Radiance HDR, or an 8-bit image decoded from sRGB); at least 3 x 2 texels."""
    if not os.path.isfile(path):
        raise ConfigError(f"file not found: {path}", key)
    try:
        img = read_image_linear(path)
    except Exception as e:  # noqa: BLE001 (any unreadable file is the same one-line error)
        raise ConfigError(f"cannot read the environment map {path}: {type(e).__name__}: {e}", key) from None
    if img.ndim != 3 or img.shape[0] < 3 or img.shape[1] < 2:
        raise ConfigError(f"an environment map needs at least 3 rows and 2 columns, got {img.shape[:2]}", key)
    if not np.all(np.isfinite(img)) or img.min() < 0.0:
        raise ConfigError("the environment map has negative or non-finite texels", key)
    return img


def _finish(scene: Scene) -> Scene:
    p = scene.tri_p
    ng = np.cross(p[:, 1] - p[:, 0], p[:, 2] - p[:, 0])
    a2 = np.linalg.norm(ng, axis=1)
    scene.tri_ng = ng / a2[:, None]
    scene.tri_area = 0.5 * a2
    scene.__post_init__()
    return scene


def _plain(x):
    """A deep copy of a scene dict in which Mitsuba transform objects (``mi.ScalarTransform4f``,
    as Mitsuba's own Python dicts hold them) have become 4x4 lists: such a dict loads unchanged."""
    if isinstance(x, dict):
        return {k: _plain(v) for k, v in x.items()}
    if isinstance(x, list):
        return [_plain(v) for v in x]
    if isinstance(x, (str, bytes, int, float, bool, type(None), np.ndarray, tuple)):
        return copy.deepcopy(x)
    m = getattr(x, "matrix", None)
    if m is not None:
        return np.array(m, dtype=np.float64).tolist()
    return copy.deepcopy(x)


def load_scene_dict(d: dict, source: str = "<dict>", base_dir: str = ".") -> Scene:
    """Build a :class:`Scene` from a Mitsuba-style scene dict (not modified). Nested objects
    (film, sampler, rfilter, a shape's BSDF and emitter, twosided's BSDF) may have any key."""
    d = _plain(d)
    permissive = warnings_of(source)
    notes = list(permissive or ())
    while True:
        try:
            scene = _Builder(d, base_dir, permissive is not None).build(source)
            break
        except ConfigError as e:
            # A Mitsuba XML scene read permissively: drop a parameter the loader does not know and retry.
            if permissive is not None and e.problem.startswith("unknown parameter") and _drop_key(d, e.key):
                where = line_of(source, e.key)
                notes.append(f"{os.path.basename(where[0])}: line {where[1]}: {e.key}: dropped ({e.problem})"
                             if where else f"{e.key}: dropped ({e.problem})")
                continue
            raise locate(e.with_source(source)) from None
    scene.warnings[:0] = notes
    return _finish(scene)


def _drop_key(d: dict, key: str | None) -> bool:
    """Delete dotted ``key`` from ``d`` if it names an entry; True if one was deleted."""
    if not key:
        return False
    parts = key.split(".")
    node = d
    for p in parts[:-1]:
        if not isinstance(node, dict) or p not in node:
            return False
        node = node[p]
    if isinstance(node, dict) and parts[-1] in node and parts[-1] != "type":
        del node[parts[-1]]
        return True
    return False


def load_scene_file(path: str, overrides: dict[str, Any] | None = None,
                    defines: dict[str, str] | None = None, permissive: bool = False) -> Scene:
    """Load a YAML / JSON / Mitsuba XML scene file, applying dotted ``overrides`` (``--set``)
    first (``defines``, ``permissive``: for an XML file, see :func:`read_config_file`)."""
    d = apply_overrides(read_config_file(path, defines, permissive), overrides, path)
    return load_scene_dict(d, source=path, base_dir=os.path.dirname(os.path.abspath(path)))


__all__ = ["load_scene_dict", "load_scene_file", "read_config_file", "set_dotted", "parse_rgb", "sensor_child"]
