"""Style functions of the Stylized Rendering Equation: the plugin contract and theta.

A style is a function ``g(I; theta)`` applied at a vertex (West and Mukherjee 2024, SRE "Eq. 6"):

* ``I`` : (n, 3) linear RGB, the inner expectation at the vertex, emission included
  (``Le + integral f L cos``);
* ``theta`` : a :class:`Theta` holding the per-vertex parameters the style declared in ``needs``;
* returns (n, 3) outgoing radiance.

Styles are registered by ``type`` name (:func:`register`), take typed parameters (a pydantic
model, unknown keys rejected) and cite the paper and equation they implement. A style that is a
per-channel scalar function ``h`` (``channelwise = True``) also implements :meth:`Style.scalar`,
which the polynomial and power-series estimators fit. The common parameter ``indirect_scale``
(NL-NRC) divides I by it at depth > 0, stylizes, then multiplies back, so a style designed for
[0, 1] also behaves on indirect radiance.
"""

from __future__ import annotations

from collections.abc import Callable, Hashable
from dataclasses import dataclass
from typing import Any, ClassVar

import numpy as np
from pydantic import BaseModel, ConfigDict, ValidationError

from ..errors import ConfigError, pydantic_error

#: Every field a style may ask for. ``lifted_s`` (the lifted image coordinate of tone) is a slot
#: filled by a later module.
THETA_FIELDS = {
    "position": "(n, 3) world position",
    "normal": "(n, 3) shading normal (facing the viewer for two-sided materials)",
    "wo": "(n, 3) unit world direction toward the previous vertex",
    "uv": "(n, 2) surface texture coordinates",
    "shape_id": "(n,) int index of the shape in scene order",
    "material_id": "(n,) int index of the material (BSDF) in scene order",
    "depth": "(n,) int path depth of the vertex (0 = seen from the camera)",
    "occurrence": "(n,) int times the vertex's material occurs on the branch so far, this vertex included",
    "first_hit": "(n,) bool depth == 0",
    "flags": "(n,) int path state written by earlier vertices (0 normal, -1 disabled, k+1 switched to style k)",
    "pixel": "(n, 2) image coordinate (x, y) in pixels of the camera sample",
    "aux_frame": "auxiliary-path frames of feature lines (lines.frames.AuxView: base + n_aux paths per vertex)",
    "lifted_s": "(n, 2) lifted image coordinate in pixels (tone, S2)",
}
#: Declared in THETA_FIELDS but not built yet: a style that asks for one is refused when it is
#: made, instead of reading None at render time.
RESERVED_THETA_FIELDS: frozenset[str] = frozenset()


def check_needs(needs, key: str) -> None:
    """Refuse a style whose ``needs`` names an unknown theta field or a reserved, unbuilt one."""
    for f in sorted(needs):
        if f not in THETA_FIELDS:
            raise ConfigError(f"the style reads theta field {f!r}, which does not exist "
                              f"(fields: {', '.join(THETA_FIELDS)})", key)
        if f in RESERVED_THETA_FIELDS:
            raise ConfigError(f"the style reads theta field {f!r}, which is reserved and not built yet "
                              f"({THETA_FIELDS[f]})", key)


class Theta:
    """Per-vertex style parameters, holding only the fields that were requested.

    Reading a field that was not requested raises ``AttributeError``, so a style cannot depend
    on something it did not declare."""

    def __init__(self, n: int, fields: dict[str, Any]):
        self.n = n
        self._fields = fields

    def __getattr__(self, name):
        f = self.__dict__.get("_fields", {})
        if name in f:
            return f[name]
        if name in THETA_FIELDS:
            raise AttributeError(f"theta field {name!r} was not declared in the style's 'needs'")
        raise AttributeError(name)

    def fields(self) -> set[str]:
        return set(self._fields)

    def subset(self, idx: np.ndarray) -> "Theta":
        return Theta(len(idx), {k: (v[idx] if isinstance(v, np.ndarray) else v) for k, v in self._fields.items()})


class StyleParams(BaseModel):
    """Parameters common to every style."""

    model_config = ConfigDict(extra="forbid")
    #: At depth > 0 stylize I / indirect_scale and multiply back (NL-NRC's indirect normalisation).
    indirect_scale: float = 1.0


_REGISTRY: dict[str, type["Style"]] = {}


def register(cls: type["Style"]) -> type["Style"]:
    _REGISTRY[cls.name] = cls
    return cls


def style_types() -> list[str]:
    return sorted(_REGISTRY)


_NOT_RUN = object()  # Style._prepass_result before its prepass has run


@dataclass(frozen=True)
class Prepass:
    """A computation a style needs once per run, before any path is traced (tone's anchor cache).

    key : hashable
        Styles whose prepasses have equal keys share one run of ``run`` and its result; include
        the parameters the result depends on.
    run : ``(scene, tracer, seed) -> result``
        ``scene`` the loaded :class:`~nlnrc_style.scene.Scene` (camera and film included),
        ``tracer`` its :class:`~nlnrc_style.tracing.EmbreeTracer`, ``seed`` the run's seed (int);
        the result is any object, read by the style as :attr:`Style.prepass_result`.
    """

    key: Hashable
    run: Callable[[Any, Any, int], Any]


@dataclass
class VertexTestResult:
    """What a vertex test decides at m vertices: ``end`` (m,) bool ends the path there with
    radiance ``colour`` (m, 3) (the vertex's outgoing radiance, its subtree weight 0); the paths
    that go on have their throughput multiplied by ``scale`` (m, 3) (None: unchanged)."""

    end: np.ndarray
    colour: np.ndarray
    scale: np.ndarray | None = None


class VertexTestParams(StyleParams):
    """Parameters of a vertex-test style."""

    #: Tests run in decreasing priority at a vertex (ties: the order of ``styles``); the first
    #: that ends the path decides, and the vertex's material style applies only if none does.
    priority: int = 0


class Style:
    """Base class: subclasses set ``name``, ``citation``, ``Params``, ``needs`` and :meth:`apply`,
    and may declare a :meth:`prepass`.

    A *vertex test* (``vertex_test = True``, e.g. feature lines) is a style of another kind: it
    runs at every vertex it is bound to (globally, or by a binding) after the interaction and
    before the path branches, reads theta and ``n_random`` random numbers of its own, and may end
    the path with a colour or scale its throughput (:meth:`test`); it never branches. Tests apply
    to vertices that have no material style too, and a path-state ``then: disable`` does not turn
    them off."""

    name: ClassVar[str] = ""
    citation: ClassVar[str] = ""
    Params: ClassVar[type[StyleParams]] = StyleParams
    needs: ClassVar[frozenset[str]] = frozenset()
    channelwise: ClassVar[bool] = False
    #: True for the identity: vertices styled with it do not branch (cost nothing extra).
    is_identity: ClassVar[bool] = False
    #: True for a vertex test (see the class docstring); its Params derive from VertexTestParams.
    vertex_test: ClassVar[bool] = False
    #: Uniform random numbers per vertex a vertex test reads (its own stream).
    n_random: ClassVar[int] = 0
    #: A global vertex test that also runs where the path leaves the scene (theta there holds
    #: depth, pixel, flags and aux_frame only); it may end the path there instead of the
    #: environment's radiance.
    at_misses: ClassVar[bool] = False
    #: The deepest vertex depth a vertex test can fire at (paths deeper take the fused routes).
    max_depth: ClassVar[int] = 1 << 30
    _prepass_result: Any = _NOT_RUN  # set per instance by bind_prepass

    def __init__(self, params: StyleParams, label: str = ""):
        self.p = params
        self.label = label or self.name

    def prepass(self) -> Prepass | None:
        """The prepass this style needs, or None (the default: no prepass).

        Every declared prepass runs once per render, training run or compare
        (:meth:`nlnrc_style.resolved_run.ResolvedRun.run_prepass`), before any path is traced, and
        its result is shared by every render of the run (exact, training, cached, reference); the
        :class:`~nlnrc_style.styles.binding.StyleSet` hands it to the style, which reads it as
        :attr:`prepass_result` when it is evaluated."""
        return None

    @property
    def prepass_result(self) -> Any:
        """The result of :meth:`prepass` for the run being rendered."""
        if self._prepass_result is _NOT_RUN:
            raise RuntimeError(f"style {self.label!r} ({self.name}): its prepass has not run "
                               "(ResolvedRun.run_prepass runs it before the first render)")
        return self._prepass_result

    def bind_prepass(self, result: Any) -> None:
        """Hand the style its prepass result (:meth:`StyleSet.bind_prepass` does)."""
        self._prepass_result = result

    def required_fields(self) -> frozenset[str]:
        extra = {"depth"} if self.p.indirect_scale != 1.0 else set()
        return frozenset(self.needs) | extra

    def __call__(self, I: np.ndarray, theta: Theta) -> np.ndarray:
        """Apply the style, with indirect normalisation at depth > 0."""
        s = self.p.indirect_scale
        if s == 1.0:
            return self.apply(I, theta)
        scale = np.where(np.asarray(theta.depth) > 0, s, 1.0)
        scale = np.broadcast_to(scale, (len(I),))[:, None]
        return self.apply(I / scale, theta) * scale

    def depth_scale(self, depth: int) -> float:
        """The indirect normalisation s at ``depth`` (1 at the camera vertex)."""
        return self.p.indirect_scale if depth > 0 else 1.0

    def scalar_at(self, depth: int):
        """The per-channel map this style applies at ``depth``: x -> s h(x / s) with
        s = :meth:`depth_scale` (what :meth:`__call__` does), for estimators that fit h."""
        s = self.depth_scale(depth)
        if s == 1.0:
            return self.scalar
        return lambda x: s * self.scalar(np.asarray(x) / s)

    def taylor_at(self, depth: int):
        """Taylor coefficients of :meth:`scalar_at` (styles with ``taylor`` only): with
        f(x) = s h(x / s), the k-th coefficient about b is s^(1-k) a_k(b / s)."""
        s = self.depth_scale(depth)
        if s == 1.0:
            return self.taylor
        return lambda b, kmax: self.taylor(np.asarray(b) / s, kmax) * (s ** (1.0 - np.arange(kmax + 1)))

    def apply(self, I: np.ndarray, theta: Theta) -> np.ndarray:  # pragma: no cover - interface
        raise NotImplementedError

    def test(self, theta: Theta, u: np.ndarray) -> VertexTestResult:  # pragma: no cover - interface
        """A vertex test's decision at m vertices: theta (its declared fields), u (m, n_random)
        uniform numbers in [0, 1) of its own stream."""
        raise NotImplementedError

    def scalar(self, x: np.ndarray) -> np.ndarray:
        """Per-channel scalar map (channelwise styles only)."""
        raise NotImplementedError(f"style {self.name!r} is not channelwise")


def make_style(d: dict, key: str, label: str = "") -> Style:
    """Build a style from ``{type: name, ...params}``; errors name ``key``."""
    if not isinstance(d, dict) or "type" not in d:
        raise ConfigError(f"expected a style object with a 'type' (one of {', '.join(style_types())})", key)
    t = d["type"]
    if t not in _REGISTRY:
        raise ConfigError(f"unknown style type {t!r} (allowed: {', '.join(style_types())})", key + ".type")
    cls = _REGISTRY[t]
    body = {k: v for k, v in d.items() if k != "type"}
    try:
        params = cls.Params(**body)
    except ValidationError as e:
        raise pydantic_error(e, key, cls.Params) from None
    style = cls(params, label)
    check_needs(style.required_fields(), key)
    if "aux_frame" in style.required_fields() and not style.vertex_test:
        raise ConfigError("the style reads theta field 'aux_frame', which is read by vertex tests (feature lines) "
                          "only: the frames exist where a test runs, before the vertex branches", key)
    return style


def luminance(I: np.ndarray) -> np.ndarray:
    """Rec. 709 luminance of linear RGB (n, 3) -> (n,)."""
    return I @ np.array([0.2126, 0.7152, 0.0722])
