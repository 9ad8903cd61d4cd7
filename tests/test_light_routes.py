"""Every emitter type lights the path tree's general route as it lights the plain tracer.

The plain tracer's fused kernel and the general route's ``light_terms`` sample lights with the
same ``sample_emitter``, but the general route keeps the emitted radiance apart (fw * Le, so
emitter styles can act on Le). That split once dropped directional lights (fw of an infinitely
far light was 0), took an environment map's mean instead of its value in the sampled direction,
and a spot's intensity without its falloff; the plain tracer (the parity matrix's subject) was
right all along. An identity style at every vertex sends every vertex through the general route.
"""

from __future__ import annotations

import os
import tempfile

import numpy as np
import pytest

from nlnrc_style.integrators import PathTracer, PathTreeIntegrator
from nlnrc_style.run_config import ExactConfig
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.styles import make_style
from nlnrc_style.styles.binding import BindingSpec, StyleSet
from nlnrc_style.tracing import EmbreeTracer


def _envmap_file() -> str:
    import OpenEXR

    path = os.path.join(tempfile.gettempdir(), f"nlnrc-routes-envmap-{os.getpid()}.exr")
    if not os.path.isfile(path):
        y, x = np.mgrid[0:16, 0:32].astype(np.float32)
        img = np.stack([0.2 + 0.6 * x / 32, 0.3 + 0.4 * y / 16, 0.9 - 0.5 * y / 16], axis=-1).astype(np.float32)
        img[3:5, 20:23] = [40.0, 36.0, 30.0]
        with OpenEXR.File({"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage},
                          {"RGB": np.ascontiguousarray(img)}) as f:
            f.write(path)
    return path


LIGHTS = {
    "point": {"bulb": {"type": "point", "position": [0.3, 1.2, 0.6], "intensity": [3.0, 2.8, 2.5]}},
    "directional": {"sun": {"type": "directional", "direction": [0.4, -1.0, -0.3], "irradiance": [2.0, 1.9, 1.7]}},
    "spot": {"lamp": {"type": "spot", "cutoff_angle": 35.0, "beam_width": 15.0, "intensity": [6.0, 5.5, 5.0],
                      "to_world": {"lookat": {"origin": [0.2, 2.0, 0.6], "target": [0, 0, 0], "up": [0, 0, 1]}}}},
    "envmap": {"sky": {"type": "envmap", "filename": "ENVMAP", "scale": 1.0}},
    "constant": {"sky": {"type": "constant", "radiance": [0.8, 0.9, 1.0]}},
    "area": {"panel": {"type": "rectangle", "emitter": {"type": "area", "radiance": [4.0, 3.8, 3.5]},
                       "to_world": [{"translate": [0, 1.5, 0]}, {"rotate": {"axis": [1, 0, 0], "angle": 90}},
                                    {"scale": 0.3}]}},
}


def _scene(light: str):
    d = {"type": "scene", "integrator": {"type": "path", "max_depth": 4},
         "sensor": {"type": "perspective", "fov": 45,
                    "to_world": {"lookat": {"origin": [0, 2.2, 3.2], "target": [0, 0, 0], "up": [0, 1, 0]}},
                    "film": {"type": "hdrfilm", "width": 10, "height": 10}},
         "floor": {"type": "rectangle", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": -90}}, {"scale": 2.0}],
                   "bsdf": {"type": "diffuse", "reflectance": [0.6, 0.6, 0.5]}},
         "ball": {"type": "sphere", "center": [-0.4, 0.4, 0.0], "radius": 0.4,
                  "bsdf": {"type": "roughconductor", "material": "Au", "alpha": 0.3}}}
    for k, v in LIGHTS[light].items():
        v = dict(v)
        if v.get("filename") == "ENVMAP":
            v["filename"] = _envmap_file()
        d[k] = v
    return load_scene_dict(d)


@pytest.mark.parametrize("light", sorted(LIGHTS))
def test_every_light_reaches_the_general_route(light):
    s = _scene(light)
    plain = PathTracer(s, EmbreeTracer(s))
    ss = StyleSet(s, {"x": make_style({"type": "identity"}, "styles.x", "x")},
                  [BindingSpec(shape=k, style="x") for k in ("floor", "ball")], None)
    tree = PathTreeIntegrator(s, EmbreeTracer(s), ss, ExactConfig(inner_samples=[2, 1]))
    a = np.stack([plain.render(64, sd).images()["rgb"].mean((0, 1)) for sd in range(6)])
    b = np.stack([tree.render(32, 100 + sd).images()["rgb"].mean((0, 1)) for sd in range(6)])
    z = (b.mean(0) - a.mean(0)) / np.sqrt(a.var(0, ddof=1) / 6 + b.var(0, ddof=1) / 6)
    assert a.mean() > 0.01, "the light does not light the scene"
    assert np.all(np.abs(z) < 4.5), (light, a.mean(0), b.mean(0), z)
    np.testing.assert_allclose(b.mean(0), a.mean(0), rtol=0.03)
