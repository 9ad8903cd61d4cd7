"""What the cache models for a scene, and why: its inputs and the training effort's settings that
follow from the scene's styles and materials, each with the reason (printed by ``train``, in
``compare``'s report).

``auto`` settings are resolved here:

* ``training.query_boost: auto`` - the vertices the cached render queries get half of the batch
  draws, the vertices their bootstrapped targets read the other half (a boost of (1 - q) / q for
  a share q of query vertices, at least 1; computed per iteration by the trainer);
* ``cached.gather_glossy: auto`` - GLOSSY_GATHER one-bounce samples at the styled glossy vertices
  a cached render reaches first (rough metal, a plastic's specular coat), whose I is a sharp
  function of the view; 0 when the scene has none.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from cache.features import FeatureSpec
from nlnrc_style.integrators.nrc import ROUGH, glossy_materials

#: One-bounce samples of ``cached.gather_glossy: auto`` where a styled glossy material is seen.
GLOSSY_GATHER = 8

INPUT_REASONS = {
    "position": "I varies over the surfaces",
    "normal": "I depends on the surface's orientation",
    "roughness": "the materials' lobes differ in width",
    "albedo": "the reflectance factor of I = Le + albedo x net (and a colour hint)",
    "depth": "max_depth bounds the path: I at depth d holds the light of the bounces left",
    "flags": "bindings write path state (then: disable / switch), which changes I downstream",
    "pixel": "a style reads the pixel",
    "occurrence": "a style reads the material's occurrence count",
    "uv": "a style reads texture coordinates",
    "lifted_s": "a style reads the lifted image coordinate (deeper styled I depends on it)",
}


@dataclass
class PlanItem:
    """One setting of the cache's plan: ``key`` (a config key or ``inputs.<field>``), its value,
    and why it has that value."""

    key: str
    value: object
    reason: str

    def line(self) -> str:
        return f"  {self.key} = {self.value}: {self.reason}"


def styled_glossy(run) -> list[str]:
    """Names of the glossy materials (:func:`~nlnrc_style.integrators.nrc.glossy_materials`) that
    a binding styles (or all glossy ones under a global style)."""
    sc, ss = run.scene, run.styleset
    gl = glossy_materials(sc)
    names = sc.materials.names
    out = []
    for m in np.nonzero(gl)[0]:
        shapes = [i for i, s in enumerate(sc.shapes) if s.material == m] or [-1]
        flags = np.zeros(len(shapes), np.int64) if ss.any_flags else None
        k = ss.resolve(np.full(len(shapes), m), np.array(shapes), 0, flags)
        if np.any(k >= 0):
            out.append(names[m])
    return out


def resolve_plan(run, side) -> list[PlanItem]:
    """Resolve the ``auto`` settings of ``side`` (:class:`~.config.CachedSide`) in place for
    ``run`` and return the plan: inputs, then training effort, each with its reason."""
    spec = FeatureSpec.for_scene(run.scene, run.styleset)
    items = []
    names = spec.names()
    if "wo" not in names:
        items.append(PlanItem("inputs.wo", 0, "every material is diffuse: I does not depend on the view"))
    if "roughness" not in names:
        items.append(PlanItem("inputs.roughness", 0, "every material has the same roughness"))
    for name, w in spec.fields:
        reason = INPUT_REASONS.get(name, "")
        if name == "wo":
            gl = [run.scene.materials.names[m] for m in np.nonzero(glossy_materials(run.scene))[0]]
            reason = ("I of the glossy materials (" + ", ".join(gl) + ") depends on the view" if gl else
                      "not every material is diffuse: I of the others (glass, mirrors) depends on the view")
        items.append(PlanItem(f"inputs.{name}", w, reason))
    t, c = side.training, side.cached
    if t.query_boost == "auto":
        items.append(PlanItem("training.query_boost", "auto",
                              "half the batch draws on the vertices the cached render queries (its first rough "
                              "vertices), half on the rest, whose predictions their targets bootstrap from"))
    else:
        items.append(PlanItem("training.query_boost", t.query_boost, "set in the config"))
    if c.gather_glossy == "auto":
        gl = styled_glossy(run)
        c.gather_glossy = GLOSSY_GATHER if gl and c.gather < GLOSSY_GATHER else 0
        items.append(PlanItem("cached.gather_glossy", c.gather_glossy,
                              f"styled glossy materials ({', '.join(gl)}): I there is a sharp function of the view, so "
                              "the cache is queried one bounce later" if c.gather_glossy else
                              ("no styled glossy material" if not gl else f"cached.gather = {c.gather} gathers there")))
    else:
        items.append(PlanItem("cached.gather_glossy", c.gather_glossy, "set in the config"))
    if side.cache.split_direct:
        items.append(PlanItem("cache.split_direct", True,
                              f"set in the config: the cache learns I - Le - E[D]; the cached render adds Le and "
                              f"{c.direct_samples} lattice light samples where it queries"))
    elif len(run.scene.emitters):
        items.append(PlanItem("cache.split_direct", False,
                              "off: the cache learns all of I (true: only what light sampling leaves)"))
    used = sorted({sh.material for sh in run.scene.shapes if sh.material >= 0})
    smooth = [run.scene.materials.names[m] for m in used if run.scene.mat_roughness[m] <= ROUGH]
    if not t.through_smooth:
        items.append(PlanItem("training.through_smooth", False, "set in the config: the targets ask the cache at "
                              "smooth vertices too, which are trained like the rest"))
    elif smooth:
        items.append(PlanItem("training.through_smooth", True,
                              f"smooth materials ({', '.join(smooth)}): the cached render traces through them, so "
                              "the targets follow the paths through them too and they are not trained"))
    items.append(PlanItem("training.sensitivity_boost", t.sensitivity_boost,
                          "set in the config" if t.sensitivity_boost else
                          "off: uniform within each class of vertex (measured no better at equal iterations)"))
    return items
