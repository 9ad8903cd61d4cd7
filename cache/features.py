"""Cache inputs derived from the scene and its styles: only what the scene needs.

=============  =====  ===========================================================
field          width  contents
=============  =====  ===========================================================
position       3      world position normalised to the scene bounds, [0, 1]
normal         3      shading normal * 0.5 + 0.5
wo             3      direction to the viewer * 0.5 + 0.5, unless every material is diffuse
roughness      1      BSDF roughness in [0, 1], if the materials' roughness differs
albedo         3      BSDF albedo
depth          D      one-hot path depth (D = max_depth, capped at 16), if the depth matters
flags          S      one-hot path state (disabled, normal, switched to style k), if bindings write it
pixel          2      camera image coordinate / resolution, if a style reads ``pixel``
occurrence     1      min(occurrence, 8) / 8, if a style reads it
uv             2      texture coordinates, if a style reads them
lifted_s       2      lifted image coordinate of tone / resolution, if a style reads ``lifted_s``
                      (the styled I of deeper vertices depends on it through the training targets)
=============  =====  ===========================================================
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, field

import numpy as np

MAX_DEPTH_CAP = 16
DEFAULT_ENCODINGS = {
    "position": {"otype": "TriangleWave", "n_frequencies": 12},
    "normal": {"otype": "OneBlob", "n_bins": 4},
    "wo": {"otype": "OneBlob", "n_bins": 4},
    "roughness": {"otype": "OneBlob", "n_bins": 4},
}


def view_dependent(scene) -> bool:
    """True unless every material is Lambertian (``diffuse``): I(v) = Le + integral f L cos is
    then the same for every view direction (area lights emit alike in all directions), so the
    cache needs no ``wo``."""
    mt = scene.materials
    return any(mt.kinds[mt.mat_kind[m]].name != "diffuse" for m in range(len(mt.names)))


@dataclass
class FeatureSpec:
    """Which inputs the cache sees, in order, with their widths."""

    fields: list[tuple[str, int]]
    bounds: list[list[float]]
    width_px: int = 1
    height_px: int = 1
    n_styles: int = 0
    extra: dict = field(default_factory=dict)

    @property
    def width(self) -> int:
        return sum(w for _, w in self.fields)

    def names(self) -> list[str]:
        return [n for n, _ in self.fields]

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "FeatureSpec":
        return cls(fields=[tuple(f) for f in d["fields"]], bounds=d["bounds"], width_px=d["width_px"],
                   height_px=d["height_px"], n_styles=d["n_styles"], extra=d.get("extra", {}))

    @classmethod
    def for_scene(cls, scene, styleset) -> "FeatureSpec":
        """Derive the inputs from the scene (depth bound) and the styles (theta they read, flags)."""
        # Vertex tests (feature lines) are evaluated outside the network: only material styles' theta.
        needs = styleset.needs(tests=False) if styleset is not None else frozenset()
        fields = [("position", 3), ("normal", 3)]
        if view_dependent(scene) or "wo" in needs:
            fields.append(("wo", 3))
        if len(np.unique(scene.mat_roughness)) > 1 or "roughness" in needs:
            fields.append(("roughness", 1))
        fields.append(("albedo", 3))
        from nlnrc_style.integrators.path_tree import UNBOUNDED_DEPTH, depth_bound

        md = depth_bound(scene.integrator)  # the bound every integrator uses
        bounded = md != UNBOUNDED_DEPTH
        if bounded or "depth" in needs:
            fields.append(("depth", min(md if bounded and md >= 1 else MAX_DEPTH_CAP, MAX_DEPTH_CAP)))
        # Styles a path can be switched to (vertex tests cannot: StyleSet refuses them as targets);
        # the line dictionary is the last style of a run, so the flags keep their indices.
        n_styles = 0 if styleset is None else 1 + max(
            (k for k, st in enumerate(styleset.styles) if not st.vertex_test), default=-1)
        if styleset is not None and (styleset.any_flags or "flags" in needs):
            fields.append(("flags", 2 + n_styles))
        if "pixel" in needs:
            fields.append(("pixel", 2))
        if "occurrence" in needs:
            fields.append(("occurrence", 1))
        if "uv" in needs:
            fields.append(("uv", 2))
        if "lifted_s" in needs:
            fields.append(("lifted_s", 2))
        lo, hi = scene.bounds
        pad = 1e-3 * max(scene.extent, 1e-12)
        return cls(fields, [list(lo - pad), list(hi + pad)], scene.width, scene.height, n_styles)

    def build(self, rec) -> np.ndarray:
        """Inputs (n, width) float32 for :class:`~nlnrc_style.integrators.nrc.VertexRecords`."""
        n = len(rec)
        out = np.zeros((n, self.width), np.float32)
        lo = np.asarray(self.bounds[0])
        hi = np.asarray(self.bounds[1])
        c = 0
        for name, w in self.fields:
            if name == "position":
                out[:, c:c + 3] = np.clip((rec.p - lo) / (hi - lo), 0.0, 1.0)
            elif name == "normal":
                out[:, c:c + 3] = rec.normal * 0.5 + 0.5
            elif name == "wo":
                out[:, c:c + 3] = rec.wo * 0.5 + 0.5
            elif name == "roughness":
                out[:, c] = rec.roughness
            elif name == "albedo":
                out[:, c:c + 3] = rec.albedo
            elif name == "depth":
                out[np.arange(n), c + np.minimum(rec.depth, w - 1)] = 1.0
            elif name == "flags":
                # -1 disabled -> 0, 0 normal -> 1, k + 1 switched to style k -> k + 2
                out[np.arange(n), c + np.clip(rec.flags + 1, 0, w - 1)] = 1.0
            elif name == "pixel":
                out[:, c] = rec.pixel[:, 0] / self.width_px
                out[:, c + 1] = rec.pixel[:, 1] / self.height_px
            elif name == "occurrence":
                out[:, c] = np.minimum(rec.occurrence, 8) / 8.0
            elif name == "uv":
                out[:, c:c + 2] = rec.uv
            elif name == "lifted_s":
                out[:, c] = rec.lifted_s[:, 0] / self.width_px
                out[:, c + 1] = rec.lifted_s[:, 1] / self.height_px
            c += w
        return out

    def default_encoding(self, overrides: dict | None = None) -> dict:
        """A tiny-cuda-nn ``Composite`` encoding over the fields (per-field overrides by name)."""
        overrides = overrides or {}
        nested = []
        for name, w in self.fields:
            enc = dict(overrides.get(name, DEFAULT_ENCODINGS.get(name, {"otype": "Identity"})))
            enc["n_dims_to_encode"] = w
            nested.append(enc)
        return {"otype": "Composite", "nested": nested}
