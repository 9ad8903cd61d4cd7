"""Binding styles to a scene: by BSDF id, with shape-level overrides, or globally; path state.

:class:`StyleSet` turns the run config's ``styles`` / ``bindings`` / ``global_style`` into
lookup tables indexed by material and shape, resolves the style of each vertex, and updates
the path-state flags that a binding writes for the *later* vertices of its branch:
``then: disable`` (later vertices unstyled), ``then: enable`` (back to normal),
``then: {switch: <style>}`` (later vertices use that style).
"""

from __future__ import annotations

import copy
from collections.abc import Hashable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import ConfigError
from .base import Prepass, Style

NO_OVERRIDE = -2
UNSTYLED = -1
ACT_NONE, ACT_DISABLE, ACT_ENABLE, ACT_SWITCH = 0, 1, 2, 3


@dataclass
class BindingSpec:
    """One binding: ``style`` on a BSDF id (``bsdf``) or a shape id (``shape``, overrides)."""

    style: str
    bsdf: str | None = None
    shape: str | None = None
    skip_first_hit: bool = False
    then: str | None = None  # None, "disable", "enable", "switch"
    switch: str | None = None


class StyleSet:
    """Styles of a scene. ``styles[k]`` is the style with index k.

    Parameters
    ----------
    scene : Scene
    styles : name -> Style
    bindings : list of BindingSpec
    global_style : name or None, applied to every vertex without a binding (a vertex-test style
        named here is a test at every vertex instead)
    stylize_emitters : apply the emitter's style to radiance reached by light sampling (NL-NRC)
    tests : names of vertex-test styles that run at every vertex (the global line dictionary)
    tone : the run config's ``tone`` section (:class:`~nlnrc_style.tone.params.ToneConfig`): how
        the anchor prepass and the inversion behind theta's ``lifted_s`` work

    Vertex tests (:attr:`Style.vertex_test`) are kept apart from material styles: a binding to a
    test style runs the test at that BSDF's or shape's vertices, and :attr:`tests` lists them in
    the order they run (decreasing priority).
    """

    def __init__(self, scene, styles: dict[str, Style], bindings: list[BindingSpec], global_style: str | None,
                 stylize_emitters: bool = True, source: str = "<config>", tests=(), tone=None):
        from ..tone.params import ToneConfig

        self.names = list(styles)
        self.styles = [styles[n] for n in self.names]
        self.scene = scene
        self.tone = tone if tone is not None else ToneConfig()
        #: The anchor cache of image-space tone once the prepass has run (None before, or when no
        #: style reads ``lifted_s``).
        self.anchors = None
        for s in self.styles:
            if hasattr(s, "set_resolution"):
                s.set_resolution(scene.width)
        nm, ns = len(scene.materials.names), len(scene.shapes)
        self.mat_style = np.full(nm, UNSTYLED, np.int64)
        self.shape_style = np.full(ns, NO_OVERRIDE, np.int64)
        self.mat_skip = np.zeros(nm, bool)
        self.shape_skip = np.zeros(ns, bool)
        self.mat_act = np.zeros(nm, np.int64)
        self.shape_act = np.zeros(ns, np.int64)
        self.mat_switch = np.zeros(nm, np.int64)
        self.shape_switch = np.zeros(ns, np.int64)
        mat_ids = {n: i for i, n in enumerate(scene.materials.names)}
        shape_ids = {s.name: i for i, s in enumerate(scene.shapes)}

        def style_index(name, key):
            if name == "identity" and name not in self.names:
                return UNSTYLED
            if name not in self.names:
                defined = ", ".join(self.names) or "none"
                raise ConfigError(f"unknown style {name!r} (defined: {defined})", key, source)
            return self.names.index(name)

        is_test = [s.vertex_test for s in self.styles]
        test_mat = {k: np.zeros(nm, bool) for k, t in enumerate(is_test) if t}
        test_shape = {k: np.zeros(ns, bool) for k in test_mat}
        for i, b in enumerate(bindings):
            key = f"bindings[{i}]"
            sidx = style_index(b.style, key + ".style")
            act = {None: ACT_NONE, "disable": ACT_DISABLE, "enable": ACT_ENABLE, "switch": ACT_SWITCH}[b.then]
            sw = style_index(b.switch, key + ".switch") if act == ACT_SWITCH else 0
            if (b.bsdf is None) == (b.shape is None):
                raise ConfigError("give exactly one of 'bsdf' or 'shape'", key, source)
            if act == ACT_SWITCH and sw >= 0 and is_test[sw]:
                raise ConfigError(f"{b.switch!r} is a vertex test, not a material style to switch to", key + ".switch",
                                  source)
            if sidx >= 0 and is_test[sidx]:
                if act != ACT_NONE or b.skip_first_hit:
                    raise ConfigError(f"{b.style!r} is a vertex test: it writes no path state ('then') and runs at "
                                      "every depth ('skip_first_hit')", key, source)
                if b.bsdf is not None and b.bsdf not in mat_ids or b.shape is not None and b.shape not in shape_ids:
                    what = "bsdf" if b.bsdf is not None else "shape"
                    ids = mat_ids if b.bsdf is not None else shape_ids
                    raise ConfigError(f"unknown {'BSDF' if b.bsdf is not None else 'shape'} id "
                                      f"{getattr(b, what)!r} (scene has: {', '.join(ids)})", f"{key}.{what}", source)
                if b.bsdf is not None:
                    test_mat[sidx][mat_ids[b.bsdf]] = True
                else:
                    test_shape[sidx][shape_ids[b.shape]] = True
                continue
            if b.bsdf is not None:
                if b.bsdf not in mat_ids:
                    raise ConfigError(f"unknown BSDF id {b.bsdf!r} (scene has: {', '.join(mat_ids)})",
                                      key + ".bsdf", source)
                m = mat_ids[b.bsdf]
                self.mat_style[m], self.mat_skip[m] = sidx, b.skip_first_hit
                self.mat_act[m], self.mat_switch[m] = act, sw
            else:
                if b.shape not in shape_ids:
                    raise ConfigError(f"unknown shape id {b.shape!r} (scene has: {', '.join(shape_ids)})",
                                      key + ".shape", source)
                s = shape_ids[b.shape]
                self.shape_style[s], self.shape_skip[s], self.shape_act[s] = sidx, b.skip_first_hit, act
                self.shape_switch[s] = sw
        self.global_style = style_index(global_style, "global_style") if global_style else UNSTYLED
        global_tests = [style_index(t, f"tests[{i}]") for i, t in enumerate(tests)]
        for i, k in enumerate(global_tests):
            if k < 0 or not is_test[k]:
                raise ConfigError(f"{tests[i]!r} is not a vertex-test style", f"tests[{i}]", source)
        if self.global_style >= 0 and is_test[self.global_style]:
            global_tests.append(self.global_style)
            self.global_style = UNSTYLED
        for k in global_tests:
            test_mat[k][:] = True
            test_shape[k][:] = True
        #: Vertex tests in the order they run: (style index, material mask (M,), shape mask (S,)):
        #: the tests bound to BSDFs or shapes (material-bound line styles) first, then the global
        #: ones (the line dictionary), each group in decreasing priority.
        is_global = set(global_tests)
        self.tests = [(k, test_mat[k], test_shape[k]) for k in
                      sorted((k for k in test_mat if test_mat[k].any() or test_shape[k].any()),
                             key=lambda k: (k in is_global, -self.styles[k].p.priority, k))]
        # A BSDF binding does not reach an emissive shape: a light often shares a wall's BSDF
        # (mitsuba.cornell_box() gives its light `white`), and a style with absolute levels (cel,
        # ramp, toon) applied to the light's own vertex collapses the radiance of the scene's only
        # source. Such a shape gets the global style; a `shape:` binding styles it explicitly.
        for s_i, sh in enumerate(scene.shapes):
            if sh.emitter >= 0 and self.shape_style[s_i] == NO_OVERRIDE and self.mat_style[sh.material] >= 0:
                self.shape_style[s_i] = self.global_style
        self.stylize_emitters = stylize_emitters
        self.any_flags = bool(np.any(self.mat_act) or np.any(self.shape_act))
        # A later vertex can end ``then: disable`` (``then: enable`` / ``then: switch``): a disabled
        # path may be styled again further down.
        self.can_reenable = bool(np.any(np.isin(self.mat_act, (ACT_ENABLE, ACT_SWITCH)))
                                 or np.any(np.isin(self.shape_act, (ACT_ENABLE, ACT_SWITCH))))

    def tests_only(self) -> "StyleSet":
        """This style set with its vertex tests and no material style (the plain render of a run
        with feature lines): no vertex is styled, no path state is written."""
        out = copy.copy(self)
        out.mat_style = np.full_like(self.mat_style, UNSTYLED)
        out.shape_style = np.full_like(self.shape_style, NO_OVERRIDE)
        out.mat_act = np.zeros_like(self.mat_act)
        out.shape_act = np.zeros_like(self.shape_act)
        out.global_style = UNSTYLED
        out.any_flags = out.can_reenable = False
        return out

    @property
    def active(self) -> bool:
        """True if any vertex can be styled."""
        return bool(np.any(self.mat_style >= 0) or np.any(self.shape_style >= 0) or self.global_style >= 0
                    or np.any(self.mat_switch[self.mat_act == ACT_SWITCH] >= 0)
                    or np.any(self.shape_switch[self.shape_act == ACT_SWITCH] >= 0))

    def prepasses(self) -> dict[Hashable, tuple[Prepass, list[int]]]:
        """The prepasses the styles declare (:meth:`Style.prepass`), by key, each with the indices
        of the styles that share it; empty when no style has one."""
        out: dict[Hashable, tuple[Prepass, list[int]]] = {}
        for k, s in enumerate(self.styles):
            pp = s.prepass()
            if pp is not None:
                out.setdefault(pp.key, (pp, []))[1].append(k)
        if "lifted_s" in self.needs():
            # The anchor cache behind theta's lifted_s: the style set's own (no style binds it).
            from ..tone.anchors import build_anchors

            cfg, key, keep = self.tone, self._anchor_key(), self.lifted_shapes()
            out[key] = (Prepass(key, lambda sc, tr, seed: build_anchors(sc, tr, cfg, seed, keep=keep)), [])
        return out

    def _anchor_key(self):
        keep = self.lifted_shapes()
        return ("tone-anchors", self.tone, None if keep is None else tuple(np.nonzero(keep)[0].tolist()))

    def lifted_shapes(self) -> np.ndarray | None:
        """Shapes (S,) bool whose vertices a style reading ``lifted_s`` may style (the anchor
        prepass keeps only their anchors: no other vertex's coordinate is read), or None when
        any shape may be (a global style, a vertex test or a style switched to by path state
        reads it)."""
        reads = np.array([("lifted_s" in s.required_fields()) for s in self.styles] + [False])  # [-1]: unstyled
        if self.global_style >= 0 and reads[self.global_style]:
            return None
        if any(reads[k] for k, _, _ in self.tests):
            return None
        switched = np.concatenate([self.mat_switch[self.mat_act == ACT_SWITCH],
                                   self.shape_switch[self.shape_act == ACT_SWITCH]])
        if switched.size and reads[switched].any():
            return None
        mats = np.array([sh.material for sh in self.scene.shapes], np.int64)
        sid = np.where(self.mat_style[mats] >= 0, self.mat_style[mats], self.global_style) if len(mats) else mats
        sid = np.where(self.shape_style != NO_OVERRIDE, self.shape_style, sid)
        return reads[np.where(sid >= 0, sid, -1)]

    def bind_prepass(self, results: dict[Hashable, Any]) -> None:
        """Hand each style with a prepass its result (``results`` by prepass key); the style reads
        it as :attr:`Style.prepass_result` when it is evaluated, so the integrators need nothing.
        The anchor cache of ``lifted_s`` goes to :attr:`anchors`."""
        for key, (_, idx) in self.prepasses().items():
            for k in idx:
                self.styles[k].bind_prepass(results[key])
        if self._anchor_key() in results:
            self.anchors = results[self._anchor_key()]

    def lifter(self):
        """A :class:`~nlnrc_style.tone.lift.Lifter` over the run's anchor cache (the prepass must
        have run: :meth:`ResolvedRun.run_prepass`)."""
        from ..tone.lift import Lifter

        if self.anchors is None:
            raise RuntimeError("theta field 'lifted_s' needs the anchor prepass, which has not run "
                               "(ResolvedRun.run_prepass runs it before the first render)")
        return Lifter(self.scene, self.anchors, self.tone)

    def needs(self, tests: bool = True) -> frozenset[str]:
        """Theta fields the styles read; without ``tests`` only the material styles' (vertex
        tests such as feature lines run outside the network: the cache's inputs follow these)."""
        out: set[str] = set()
        for s in self.styles:
            if tests or not s.vertex_test:
                out |= s.required_fields()
        return frozenset(out)

    def line_note(self) -> str | None:
        """What the cache learns of the vertex tests (feature lines), for ``train`` to print."""
        if not self.tests:
            return None
        deepest = max(self.styles[k].max_depth for k, _, _ in self.tests)
        return (f"vertex tests ({', '.join(self.names[k] for k, _, _ in self.tests)}): evaluated geometrically "
                f"outside the cache, at depths <= {deepest}; no cache input (their theta, auxiliary frames, "
                "is not an input; a line deeper than the vertex a cached render queries is in the training targets "
                "as an average over prefixes)")

    def resolve(self, mat: np.ndarray, shape: np.ndarray, depth: int, flags: np.ndarray | None) -> np.ndarray:
        """Style index per vertex (UNSTYLED = -1). mat, shape : (n,) int ; flags : (n,) path state."""
        sid = np.where(self.mat_style[mat] >= 0, self.mat_style[mat], self.global_style)
        skip = self.mat_skip[mat]
        ov = self.shape_style[shape]
        has = ov != NO_OVERRIDE
        sid = np.where(has, ov, sid)
        skip = np.where(has, self.shape_skip[shape], skip)
        if depth == 0:
            sid = np.where(skip, UNSTYLED, sid)
        if flags is not None:
            sid = np.where(flags == -1, UNSTYLED, np.where(flags > 0, flags - 1, sid))
        return sid

    def update_flags(self, mat: np.ndarray, shape: np.ndarray, flags: np.ndarray) -> np.ndarray:
        """Path state after passing the vertices (for their later vertices)."""
        has = self.shape_style[shape] != NO_OVERRIDE
        act = np.where(has, self.shape_act[shape], self.mat_act[mat])
        sw = np.where(has, self.shape_switch[shape], self.mat_switch[mat])
        out = np.where(act == ACT_DISABLE, -1, flags)
        out = np.where(act == ACT_ENABLE, 0, out)
        return np.where(act == ACT_SWITCH, sw + 1, out)
