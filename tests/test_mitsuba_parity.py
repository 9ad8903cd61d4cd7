"""Parity with Mitsuba 3 (``scalar_rgb``): every BSDF, emitter, sensor and a few ``to_world`` forms.

Each case renders one scene dict with both renderers at a tiny resolution, each as ``REPS``
independent seeds; the spread across the seeds gives each side's variance of the mean, so the
tolerance comes from the two renders' own noise. Per 4x4-pixel block and channel,
z = (ours - mitsuba) / sqrt(var_ours + var_mitsuba). With REPS seeds per side z is close to a
Student t with about 2 (REPS - 1) degrees of freedom, so under parity:

* at most ``MAX_OUTLIERS`` of the block-channels have |z| > 4 (expected under parity: < 0.1);
* the mean of z^2 over the block-channels is at most ``MAX_MEAN_Z2`` (expected ~1.1; a bias of
  b block standard deviations everywhere gives 1 + b^2, so with ~1 % block noise a broad bias of
  ~1.5 % fails);
* the global mean per channel is within 4 sigma.

The renders are seeded, so the test is deterministic. Run with ``-s`` to see each case's figures.
"""

from __future__ import annotations

import copy
import os
import zlib

import mitsuba_ref as mr  # tests/ is on sys.path (rootdir conftest)
import numpy as np
import pytest
from conftest import REPO

from nlnrc_style.bsdfs import BSDF_PLUGINS
from nlnrc_style.render import BUILTIN_DIR
from nlnrc_style.scene.loader import read_config_file

REPS = 16
SPP = 32  # per seed: 512 spp per side (16 seeds: a better variance estimate than 8 x 64)
MAX_OUTLIERS_FRAC = 0.02
MAX_MEAN_Z2 = 2.0
MESH_TORUS = os.path.join(REPO, "configs", "meshes", "torus.obj")  # has vertex normals
MESH_ICO = os.path.join(REPO, "configs", "meshes", "ico.ply")  # no normals

RESULTS: dict[str, mr.Comparison] = {}


def _cornell(width=24, height=24, max_depth=8, **integ):
    d = read_config_file(os.path.join(BUILTIN_DIR, "cornell-box.yaml"))
    d["sensor"]["film"].update(width=width, height=height)
    d["integrator"].update(max_depth=max_depth, **integ)
    return d


def _cornell_with(obj: dict, boxes: bool = False, **kw) -> dict:
    d = _cornell(**kw)
    if not boxes:
        del d["small-box"], d["large-box"]
    d["object"] = obj
    return d


def _sphere(bsdf):
    return {"type": "sphere", "center": [0.05, -0.45, 0.1], "radius": 0.5, "bsdf": bsdf}


def _mesh(bsdf):
    # OBJ torus with file normals, placed with a step list.
    return {"type": "obj", "filename": MESH_TORUS, "bsdf": bsdf,
            "to_world": [{"translate": [0.0, -0.45, 0.1]}, {"rotate": {"axis": [1, 0, 0], "angle": 55}},
                         {"scale": 0.85}]}


BSDFS = {
    "diffuse": {"type": "diffuse", "reflectance": {"type": "rgb", "value": [0.2, 0.6, 0.4]}},
    "conductor": {"type": "conductor", "material": "Au"},
    "roughconductor": {"type": "roughconductor", "material": "Cu", "alpha": 0.2, "distribution": "ggx"},
    "roughconductor_aniso": {"type": "roughconductor", "material": "Al", "alpha_u": 0.04, "alpha_v": 0.4,
                             "distribution": "ggx"},
    "dielectric": {"type": "dielectric", "int_ior": 1.5, "ext_ior": 1.0},
    "thindielectric": {"type": "thindielectric", "int_ior": 1.5, "ext_ior": 1.0,
                       "specular_transmittance": [0.9, 0.7, 0.5]},
    "roughdielectric": {"type": "roughdielectric", "int_ior": "bk7", "ext_ior": "air", "alpha": 0.25,
                        "distribution": "ggx"},
    "plastic": {"type": "plastic", "diffuse_reflectance": [0.1, 0.3, 0.7], "int_ior": 1.5},
    "plastic_nonlinear": {"type": "plastic", "diffuse_reflectance": [0.7, 0.3, 0.1], "nonlinear": True},
    "roughplastic": {"type": "roughplastic", "diffuse_reflectance": [0.1, 0.3, 0.7], "alpha": 0.2,
                     "distribution": "ggx"},
    "roughconductor_beckmann": {"type": "roughconductor", "material": "Cu", "alpha": 0.2,
                                "distribution": "beckmann"},
    "roughdielectric_beckmann": {"type": "roughdielectric", "int_ior": 1.5, "alpha": 0.2,
                                 "distribution": "beckmann"},
    "roughplastic_beckmann": {"type": "roughplastic", "diffuse_reflectance": [0.7, 0.3, 0.1], "alpha": 0.2,
                              "distribution": "beckmann"},
    # Two nested BSDFs of the same sampling density: Mitsuba's blend is unbiased only then (it
    # gives MIS the picked BSDF's pdf; tests/test_blend.py checks ours against the linear mix).
    "blendbsdf": {"type": "blendbsdf", "weight": 0.4,
                  "a": {"type": "roughconductor", "material": "Cu", "alpha": 0.15, "distribution": "ggx"},
                  "b": {"type": "roughconductor", "material": "Au", "alpha": 0.15, "distribution": "ggx",
                        "specular_reflectance": [0.9, 0.8, 1.0]}},
    "principled": {"type": "principled", "base_color": [0.7, 0.25, 0.1], "roughness": 0.35},
    "principled_metallic": {"type": "principled", "base_color": [0.9, 0.65, 0.3], "metallic": 0.85,
                            "roughness": 0.3, "spec_tint": 0.4, "specular": 0.7},
    "principled_glass": {"type": "principled", "base_color": [0.85, 0.95, 1.0], "spec_trans": 1.0,
                         "roughness": 0.2, "eta": 1.5},
    "principled_frosted": {"type": "principled", "base_color": [0.9, 0.6, 0.3], "spec_trans": 0.6, "roughness": 0.45,
                           "metallic": 0.2, "specular": 0.6, "clearcoat": 0.5},
    "principled_sheen_clearcoat": {"type": "principled", "base_color": [0.2, 0.3, 0.8], "roughness": 0.6,
                                   "sheen": 0.8, "sheen_tint": 0.5, "clearcoat": 1.0, "clearcoat_gloss": 0.7,
                                   "flatness": 0.4},
    "principledthin": {"type": "principledthin", "base_color": [0.8, 0.5, 0.3], "spec_trans": 0.5, "roughness": 0.3,
                       "diff_trans": 0.6, "sheen": 0.5, "spec_tint": 0.3},
    "principledthin_leaf": {"type": "principledthin", "base_color": [0.25, 0.6, 0.15], "roughness": 0.6,
                            "diff_trans": 1.2, "flatness": 0.3},
}


def _bsdf_cases():
    cases = {}
    for name, b in BSDFS.items():
        cases[f"{name}-sphere"] = lambda b=b: _cornell_with(_sphere(b))
        cases[f"{name}-mesh"] = lambda b=b: _cornell_with(_mesh(b))
    # Each BSDF on a sphere under a sky, over a floor: no small light, so little noise and a tight
    # test of the BSDF's own reflectance (a Fresnel bug hides in the Cornell box's caustic noise).
    for name, b in BSDFS.items():
        cases[f"{name}-sky"] = lambda b=b: _sky_ball(b)
    # A PLY without normals (320 faces) under the sky, as it is and with face_normals: Mitsuba
    # computes smooth vertex normals for a mesh file without them unless face_normals is set; we
    # shade it flat either way, so the first case fails (see the report).
    def ply(**kw):
        d = _sky_ball(BSDFS["diffuse"])
        d["object"] = {"type": "ply", "filename": MESH_ICO, "bsdf": BSDFS["conductor"],
                       "to_world": [{"translate": [0, 0.5, 0.2]}, {"scale": 0.5}], **kw}
        return d
    cases["conductor-ply_no_normals_sky"] = ply
    cases["conductor-ply_face_normals_sky"] = lambda: ply(face_normals=True)
    # twosided: the shape's normals point inwards, so a one-sided BSDF would be black from outside.
    two = {"type": "twosided", "bsdf": BSDFS["diffuse"]}
    cases["twosided-sphere"] = lambda: _cornell_with(dict(_sphere(two), flip_normals=True))
    cases["twosided-mesh"] = lambda: _cornell_with(dict(_mesh(two), flip_normals=True))
    # Anisotropic microfacets on a flat panel facing the camera, where Mitsuba's tangent (the
    # rectangle's dp/du, its to_world x axis) and ours (Duff et al.'s basis of the normal) agree:
    # the BSDFs themselves. Turned by 90 degrees about its normal, Mitsuba's highlight turns with
    # the panel and ours does not (see the report of this test: shading frames ignore dp/du).
    for dist, (au, av) in {"ggx": (0.08, 0.4), "beckmann": (0.4, 0.08)}.items():
        for turn in (0, 90):
            b = {"type": "roughconductor", "material": "Au", "alpha_u": au, "alpha_v": av, "distribution": dist}
            if turn and dist == "beckmann":
                continue
            panel = {"type": "rectangle", "bsdf": b,
                     "to_world": [{"translate": [0, -0.1, -0.5]}, {"rotate": {"axis": [0, 0, 1], "angle": turn}},
                                  {"scale": 0.6}]}
            cases[f"roughconductor_aniso_{dist}-panel_turned_{turn}"] = lambda panel=panel: _cornell_with(panel)
    principled_aniso = {"type": "principled", "base_color": [0.8, 0.7, 0.3], "metallic": 1.0, "roughness": 0.4,
                        "anisotropic": 0.8}
    cases["principled_aniso-panel"] = lambda: _cornell_with(
        {"type": "rectangle", "bsdf": principled_aniso, "to_world": [{"translate": [0, -0.1, -0.5]}, {"scale": 0.6}]})
    # mask: a constant-opacity cut-out around a glossy and around a diffuse BSDF (the null
    # interaction lets light and paths through; MIS sees the opacity-scaled pdf).
    for name, inner in (("roughconductor", BSDFS["roughconductor"]), ("twosided_diffuse", two)):
        m = {"type": "mask", "opacity": 0.35, "bsdf": inner}
        cases[f"mask_{name}-sphere"] = lambda m=m: _cornell_with(_sphere(m))
        cases[f"mask_{name}-sky"] = lambda m=m: _sky_ball(m)
    cases["mask_blendbsdf-sky"] = lambda: _sky_ball({"type": "mask", "opacity": 0.6, "bsdf": BSDFS["blendbsdf"]})
    two_blend = {"type": "twosided", "bsdf": BSDFS["blendbsdf"]}
    cases["twosided_blendbsdf-mesh"] = lambda: _cornell_with(dict(_mesh(two_blend), flip_normals=True))
    two_rc = {"type": "twosided", "bsdf": BSDFS["roughconductor"]}
    cases["twosided_roughconductor-mesh"] = lambda: _cornell_with(dict(_mesh(two_rc), flip_normals=True))
    return cases


# -- emitters --------------------------------------------------------------------------------
def _open_scene(width=24, height=24):
    """A floor with three objects in the open, seen from above at an angle."""
    return {
        "type": "scene",
        "integrator": {"type": "path", "max_depth": 6},
        "sensor": {"type": "perspective", "fov": 45,
                   "to_world": {"lookat": {"origin": [0, 2.2, 3.2], "target": [0, 0, 0], "up": [0, 1, 0]}},
                   "film": {"type": "hdrfilm", "width": width, "height": height}},
        "floor": {"type": "rectangle", "to_world": [{"rotate": {"axis": [1, 0, 0], "angle": -90}}, {"scale": 2.0}],
                  "bsdf": {"type": "diffuse", "reflectance": [0.6, 0.6, 0.5]}},
        "ball": {"type": "sphere", "center": [-0.6, 0.4, 0.0], "radius": 0.4,
                 "bsdf": {"type": "plastic", "diffuse_reflectance": [0.7, 0.2, 0.1]}},
        "metal": {"type": "sphere", "center": [0.55, 0.35, 0.2], "radius": 0.35,
                  "bsdf": {"type": "roughconductor", "material": "Au", "alpha": 0.3}},
        "block": {"type": "cube", "to_world": [{"translate": [0.1, 0.25, -0.8]},
                                               {"rotate": {"axis": [0, 1, 0], "angle": 30}}, {"scale": 0.25}],
                  "bsdf": {"type": "diffuse", "reflectance": [0.2, 0.3, 0.8]}},
    }


def _envmap_file() -> str:
    """A small EXR environment map (written once per process to the temporary folder)."""
    import tempfile

    import OpenEXR

    path = os.path.join(tempfile.gettempdir(), f"nlnrc-parity-envmap-{os.getpid()}.exr")
    if not os.path.isfile(path):
        h, w = 16, 32
        y, x = np.mgrid[0:h, 0:w].astype(np.float32)
        img = np.stack([0.2 + 0.6 * x / w, 0.3 + 0.4 * y / h, 0.9 - 0.5 * y / h], axis=-1).astype(np.float32)
        img[3:5, 20:23] = [40.0, 36.0, 30.0]
        header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
        with OpenEXR.File(header, {"RGB": np.ascontiguousarray(img)}) as f:
            f.write(path)
    return path


def _sky_ball(bsdf):
    d = _open_scene()
    del d["ball"], d["metal"]
    d["object"] = {"type": "sphere", "center": [0.0, 0.55, 0.2], "radius": 0.55, "bsdf": bsdf}
    d["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": [0.9, 1.0, 1.2]}}
    d["integrator"]["max_depth"] = 12
    return d


def _emitter_cases():
    cases = {}

    def bare_light():
        # An area light given no BSDF (Mitsuba makes it black, other shapes grey): a wide panel
        # close over the floor, so a grey light would reflect the floor's light back down.
        d = _cornell()
        del d["small-box"], d["large-box"]
        d["light"] = {"type": "rectangle", "emitter": {"type": "area", "radiance": [3.0, 2.6, 2.2]},
                      "to_world": [{"translate": [0.0, -0.3, 0.0]}, {"rotate": {"axis": [1, 0, 0], "angle": 90}},
                                   {"scale": 0.8}]}
        return d

    cases["area_light_without_bsdf-cornell"] = bare_light

    def point():
        d = _cornell_with(_sphere(BSDFS["plastic"]), boxes=False)
        d["light"].pop("emitter")
        d["bulb"] = {"type": "point", "position": [0.3, 0.6, 0.4], "intensity": [4.0, 3.5, 3.0]}
        return d

    def point_to_world():
        d = point()
        d["bulb"] = {"type": "point", "to_world": {"translate": [-0.3, 0.5, 0.3]}, "intensity": 3.0}
        return d

    def directional():
        d = _open_scene()
        d["sun"] = {"type": "directional", "direction": [0.4, -1.0, -0.3], "irradiance": [3.0, 2.8, 2.5]}
        d["sky"] = {"type": "constant", "radiance": 0.2}
        return d

    def directional_to_world():
        d = _open_scene()
        d["sun"] = {"type": "directional", "to_world": {"lookat": {"origin": [0, 0, 0], "target": [-0.5, -1, 0.2],
                                                                  "up": [0, 0, 1]}}, "irradiance": 2.0}
        return d

    def spot():
        # The floor sees the full beam, the ramp to the cutoff and the dark outside of the cone.
        d = _open_scene()
        d["lamp"] = {"type": "spot", "cutoff_angle": 35.0, "beam_width": 15.0, "intensity": [6.0, 5.5, 5.0],
                     "to_world": {"lookat": {"origin": [0.2, 2.0, 0.6], "target": [0, 0, 0], "up": [0, 0, 1]}}}
        d["sky"] = {"type": "constant", "radiance": 0.05}
        return d

    def envmap(rotate=False):
        # A 16 x 32 map with a small bright patch (a sun) over a colour gradient: the camera sees
        # the sky (the map's orientation and interpolation), the floor its light (sampling, MIS).
        d = _open_scene()
        d["sky"] = {"type": "envmap", "filename": _envmap_file(), "scale": 1.5}
        if rotate:
            d["sky"]["to_world"] = {"rotate": {"axis": [0, 1, 0], "angle": 70}}
        return d

    def constant():
        d = _open_scene()
        d["sky"] = {"type": "constant", "radiance": {"type": "rgb", "value": [0.8, 0.9, 1.1]}}
        return d

    def area_sphere():
        # A small emissive sphere as the only light (one-sided, outward). Its shadow rays from the
        # walls (farther from the origin than the lamp) reached the lamp itself before a fix.
        d = _cornell_with(_sphere(BSDFS["roughconductor"]), boxes=False)
        del d["light"]
        d["lamp"] = {"type": "sphere", "center": [-0.35, 0.4, 0.3], "radius": 0.15,
                     "emitter": {"type": "area", "radiance": [12.0, 10.0, 8.0]}}
        return d

    def cornell_plus_point():
        # Area-light selection pdf with two emitters, and emission MIS's emitter count: the BSDF-sampled
        # hits of the area light on the glossy sphere and boxes weigh against 1/2 of its light pdf.
        d = _cornell_with(_sphere({"type": "roughconductor", "material": "Ag", "alpha": 0.1}), boxes=True)
        d["large-box"]["bsdf"] = {"type": "roughconductor", "material": "Al", "alpha": 0.3}
        d["bulb"] = {"type": "point", "position": [0.5, 0.2, 0.6], "intensity": [1.5, 1.5, 2.0]}
        return d

    def glowing_ceiling_plus_point():
        # emission_mis's emitter count: the whole ceiling glows, so near it (and on the rough ball)
        # the BSDF and light pdfs of the ceiling are alike and a wrong 1/n_emitters in the MIS weight
        # of BSDF-sampled hits moves the image by several percent.
        d = _cornell_with(_sphere({"type": "roughconductor", "material": "Cu", "alpha": 0.35,
                                   "distribution": "ggx"}), boxes=False)
        del d["light"]
        d["ceiling"]["emitter"] = {"type": "area", "radiance": [1.2, 1.1, 1.0]}
        d["bulb"] = {"type": "point", "position": [0.5, -0.2, 0.6], "intensity": [1.0, 1.0, 1.2]}
        return d

    def several_open():
        # Constant sky + point + an area rectangle in the open: three emitter types at once.
        d = _open_scene()
        d["sky"] = {"type": "constant", "radiance": 0.3}
        d["bulb"] = {"type": "point", "position": [1.0, 1.5, 1.0], "intensity": [3.0, 2.5, 2.0]}
        # A unit rotation axis: with [1, 0, 1] the (Mitsuba-compatible, unnormalised) rotation
        # shears the rectangle, and Mitsuba 3.9's rectangle emitter then lights a floor point 40-57 %
        # too dark against numerical integration (ours matches it to 0.4 %).
        h = 0.5 ** 0.5
        d["panel"] = {"type": "rectangle",
                      "to_world": [{"translate": [-1.0, 1.6, 0.5]}, {"rotate": {"axis": [h, 0, h], "angle": 120}},
                                   {"scale": 0.4}],
                      "emitter": {"type": "area", "radiance": [4.0, 4.0, 6.0]}}
        return d

    cases.update({"emitter-point": point, "emitter-point_to_world": point_to_world, "emitter-constant": constant,
                  "emitter-area_sphere": area_sphere, "emitters-cornell_plus_point": cornell_plus_point,
                  "emitters-glowing_ceiling_plus_point": glowing_ceiling_plus_point,
                  "emitters-sky_point_area": several_open, "emitter-directional": directional,
                  "emitter-directional_to_world": directional_to_world, "emitter-spot": spot,
                  "emitter-envmap": envmap, "emitter-envmap_rotated": lambda: envmap(True)})
    return cases


# -- sensors ---------------------------------------------------------------------------------
def _sensor_cases():
    cases = {}
    # smaller / larger on a portrait film, so that each of the five picks another axis than x on landscape.
    for axis, (w, h) in {"x": (32, 20), "y": (32, 20), "smaller": (20, 32), "larger": (20, 32),
                         "diagonal": (32, 20)}.items():
        def f(axis=axis, w=w, h=h):
            d = _cornell(width=w, height=h)
            d["sensor"]["fov_axis"] = axis
            d["sensor"]["fov"] = 30.0
            return d
        cases[f"sensor-perspective_fov_{axis}"] = f

    def thinlens():
        d = _cornell_with(_sphere(BSDFS["plastic"]), boxes=True, width=28, height=20)
        d["sensor"]["type"] = "thinlens"
        d["sensor"]["aperture_radius"] = 0.12
        d["sensor"]["focus_distance"] = 3.0
        return d

    cases["sensor-thinlens"] = thinlens

    def orthographic(w=28, h=20):
        # The view is to_world's [-1, 1] x [-1/aspect, 1/aspect], scaled to the box's width.
        d = _cornell_with(_sphere(BSDFS["roughconductor"]), boxes=True, width=w, height=h)
        d["sensor"] = {"type": "orthographic", "film": d["sensor"]["film"],
                       "to_world": [{"lookat": {"origin": [0.3, 0.4, 4.0], "target": [0, 0, 0], "up": [0, 1, 0]}},
                                    {"scale": [1.1, 1.1, 1.0]}]}
        return d

    cases["sensor-orthographic"] = orthographic
    cases["sensor-orthographic_portrait"] = lambda: orthographic(20, 28)

    # hdrfilm crop windows: a 24 x 16 window, off-centre, of a 64 x 48 film (the image is the
    # window's), for the pinhole, the thin lens and the orthographic camera.
    def crop(make):
        d = make()
        d["sensor"]["film"].update(width=64, height=48, crop_offset_x=30, crop_offset_y=8, crop_width=24,
                                   crop_height=16)
        return d

    cases["sensor-perspective_crop"] = lambda: crop(lambda: _cornell_with(_sphere(BSDFS["plastic"]), boxes=True))
    cases["sensor-thinlens_crop"] = lambda: crop(thinlens)
    cases["sensor-orthographic_crop"] = lambda: crop(orthographic)
    return cases


# -- to_world forms --------------------------------------------------------------------------
def _rot_matrix():
    a = np.radians(35.0)
    r = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
    m = np.eye(4)
    m[:3, :3] = r @ np.diag([0.35, 0.5, 0.25])
    m[:3, 3] = [0.3, -0.5, 0.2]
    return m


def _transform_cases():
    def matrix():
        d = _cornell()
        d["small-box"]["to_world"] = {"matrix": _rot_matrix().tolist()}
        d["large-box"]["to_world"] = _rot_matrix().ravel().tolist()  # flat row-major
        d["large-box"]["to_world"][3] = -0.4
        d["sensor"]["to_world"] = {"matrix": [[-1, 0, 0, 0.1], [0, 1, 0, 0.05], [0, 0, -1, 3.9], [0, 0, 0, 1]]}
        return d

    def steps():
        d = _cornell()
        d["small-box"]["to_world"] = [{"translate": [0.3, -0.55, 0.3]},
                                      {"rotate": {"axis": [1, 1, 0], "angle": 40}},
                                      {"scale": [0.3, 0.15, 0.25]}, {"rotate": {"axis": [0, 0, 1], "angle": 20}}]
        d["large-box"]["to_world"] = {"translate": [-0.35, -0.5, -0.2], "rotate": {"axis": [0, 1, 0], "angle": 50},
                                      "scale": 0.35}
        return d

    def lookat():
        d = _cornell()
        d["sensor"]["to_world"] = {"lookat": {"origin": [0.6, 0.3, 3.5], "target": [-0.1, -0.2, 0.0],
                                              "up": [0.2, 1, 0]}}
        return d

    return {"to_world-matrix": matrix, "to_world-steps": steps, "to_world-lookat": lookat}


# -- Russian roulette inside glass -----------------------------------------------------------
def _rr_cases():
    """Russian roulette from the first bounce, with most paths inside glass (eta^2 in the rule)."""
    def cornell(rr_depth=1):
        d = _cornell_with(_sphere(BSDFS["dielectric"]), boxes=True, max_depth=24, rr_depth=rr_depth)
        d["small-box"]["bsdf"] = {"type": "roughdielectric", "int_ior": 1.7, "alpha": 0.1, "distribution": "ggx"}
        # Lifted off the floor: a glass face coplanar with the floor is ambiguous (which surface a
        # ray inside the glass meets first) and the two renderers break the tie differently (-4 %).
        d["small-box"]["to_world"][0] = {"translate": [0.335, -0.69, 0.38]}
        return d

    def sky(rr_depth=1):
        d = _sky_ball(BSDFS["dielectric"])
        d["block"]["bsdf"] = {"type": "roughdielectric", "int_ior": 1.7, "alpha": 0.1, "distribution": "ggx"}
        d["block"]["to_world"][0] = {"translate": [0.1, 0.27, -0.8]}
        d["integrator"].update(max_depth=24, rr_depth=rr_depth)
        return d

    return {"rr-glass_cornell_rr_depth_1": cornell, "rr-glass_sky_rr_depth_1": sky}


# -- textures --------------------------------------------------------------------------------------
_TEX_DIR: list[str] = []


def _texture_png() -> str:
    """A 48 x 32 8-bit PNG of coloured blobs and a sharp bar (written once per session)."""
    if not _TEX_DIR:
        import tempfile

        from PIL import Image

        _TEX_DIR.append(tempfile.mkdtemp(prefix="nlnrc-tex-"))
        y, x = np.mgrid[0:32, 0:48] / np.array([32.0, 48.0])[:, None, None]
        img = np.stack([0.5 + 0.5 * np.sin(7 * x), 0.5 + 0.5 * np.cos(5 * y), 0.3 + 0.6 * x * y], -1)
        img[10:14] = [0.05, 0.9, 0.1]
        Image.fromarray((np.clip(img, 0, 1) * 255).astype(np.uint8)).save(os.path.join(_TEX_DIR[0], "blobs.png"))
    return os.path.join(_TEX_DIR[0], "blobs.png")


def _normal_png() -> str:
    """A 40 x 40 8-bit PNG normal map (x -> (x + 1) / 2) of a bumpy height field (once per session)."""
    path = os.path.join(os.path.dirname(_texture_png()), "normals.png")
    if not os.path.isfile(path):
        from PIL import Image

        y, x = np.mgrid[0:40, 0:40] / 40.0
        gx = 2.4 * np.cos(6 * np.pi * x) * np.sin(4 * np.pi * y)
        gy = 1.6 * np.sin(6 * np.pi * x) * np.cos(4 * np.pi * y)
        n = np.stack([-gx, -gy, np.ones_like(x)], -1)
        n /= np.linalg.norm(n, axis=-1, keepdims=True)
        Image.fromarray(np.round((n + 1.0) * 127.5).astype(np.uint8)).save(path)
    return path


def _textured_light(d: dict, key: str, radiance: dict) -> dict:
    """Scene ``d`` with the area light of shape ``key`` given the radiance texture ``radiance``."""
    d[key]["emitter"] = {"type": "area", "radiance": radiance}
    return d


def _texture_cases():
    checker = {"type": "checkerboard", "color0": [0.8, 0.7, 0.1], "color1": [0.1, 0.2, 0.6], "to_uv": {"scale": 4}}

    def bitmap(**kw):
        return {"type": "bitmap", "filename": _texture_png(), **kw}

    def back_wall(bsdf):
        d = _cornell()
        d["back"]["bsdf"] = bsdf
        return d

    return {
        # The back wall of the Cornell box (a rectangle's uv) with a bilinear bitmap, tiled.
        "texture_bitmap_diffuse-cornell_back_wall": lambda: back_wall(
            {"type": "diffuse", "reflectance": bitmap(to_uv={"scale": [2, 3, 1]})}),
        # A plastic sphere (the analytic sphere's uv) under the sky, both plastic modes.
        "texture_checker_plastic-sky": lambda: _sky_ball({"type": "plastic", "diffuse_reflectance": checker}),
        "texture_bitmap_plastic_nonlinear-sky": lambda: _sky_ball(
            {"type": "plastic", "nonlinear": True, "diffuse_reflectance": bitmap(filter_type="nearest")}),
        "texture_bitmap_roughplastic-mesh": lambda: _cornell_with(_mesh(
            {"type": "roughplastic", "alpha": 0.2, "distribution": "ggx", "diffuse_reflectance": bitmap(),
             "specular_reflectance": checker})),
        # Roughness from a texture (GGX alpha per hit), and a textured specular reflectance.
        "texture_alpha_roughconductor-sky": lambda: _sky_ball(
            {"type": "roughconductor", "material": "Cu", "distribution": "ggx",
             "alpha": {"type": "checkerboard", "color0": 0.05, "color1": 0.5, "to_uv": {"scale": 3}},
             "specular_reflectance": bitmap()}),
        "texture_transmittance_roughdielectric-sky": lambda: _sky_ball(
            {"type": "roughdielectric", "int_ior": 1.5, "alpha": 0.1, "distribution": "ggx",
             "specular_transmittance": checker}),
        # The principled BSDF with a textured base colour, roughness and metallic.
        "texture_principled-sky": lambda: _sky_ball(
            {"type": "principled", "base_color": bitmap(), "specular": 0.6,
             "roughness": {"type": "checkerboard", "color0": 0.15, "color1": 0.6, "to_uv": {"scale": 3}},
             "metallic": {"type": "checkerboard", "color0": 0.0, "color1": 0.9, "to_uv": {"scale": 2}}}),
        # A blend of two diffuse BSDFs whose weight is a bitmap (its luminance; see BSDFS["blendbsdf"]).
        "texture_blend_weight-sky": lambda: _sky_ball(
            {"type": "blendbsdf", "weight": bitmap(),
             "a": {"type": "diffuse", "reflectance": [0.1, 0.3, 0.7]},
             "b": {"type": "diffuse", "reflectance": [0.8, 0.5, 0.1]}}),
        # Normal maps: a bitmap of normals on the back wall (a rectangle's frame) under rough
        # plastic, and a constant tilt on a sphere, twosided around the map; bump maps of the
        # blobs' luminance on an analytic sphere (its dp/du, dp/dv) and on a mesh with vertex
        # normals (its face uv: barycentric), the latter inside a twosided with the default
        # shadowing off.
        "normalmap_bitmap_roughplastic-cornell_back_wall": lambda: back_wall(
            {"type": "normalmap", "normalmap": bitmap(filename=_normal_png(), raw=True, to_uv={"scale": [2, 2, 1]}),
             "bsdf": {"type": "roughplastic", "alpha": 0.15, "distribution": "ggx",
                      "diffuse_reflectance": [0.6, 0.55, 0.4]}}),
        "normalmap_twosided_roughconductor-sky": lambda: _sky_ball(
            {"type": "twosided", "bsdf": {"type": "normalmap", "normalmap": [0.62, 0.41, 0.9],
                                          "bsdf": {"type": "roughconductor", "material": "Au", "alpha": 0.2,
                                                   "distribution": "ggx"}}}),
        "bumpmap_roughconductor-sky_sphere": lambda: _sky_ball(
            {"type": "bumpmap", "scale": 0.1, "h": bitmap(raw=True), "bsdf": BSDFS["roughconductor"]}),
        "bumpmap_plastic_twosided-mesh": lambda: _cornell_with(_mesh(
            {"type": "bumpmap", "scale": 0.2, "use_shadowing_function": False, "h": bitmap(raw=True),
             "bsdf": {"type": "twosided", "bsdf": {"type": "plastic", "diffuse_reflectance": [0.2, 0.5, 0.8]}}})),
        # Textured area lights (Mitsuba's radiance looked up at the point's uv): the Cornell box's
        # back wall (a rectangle) lit by a bitmap beside the box's own light, and an emissive
        # sphere with a checkerboard, both seen directly and through light sampling.
        "texture_area_radiance_bitmap-cornell_back_wall": lambda: _textured_light(_cornell(), "back", bitmap()),
        "texture_area_radiance_checker-sphere": lambda: _textured_light(
            _cornell_with({"type": "sphere", "center": [0.1, -0.3, 0.2], "radius": 0.3}), "object",
            {"type": "checkerboard", "color0": [0.9, 0.8, 0.3], "color1": [0.1, 0.3, 0.8],
             "to_uv": {"scale": [2, 1, 1]}}),
        # A blend of two textured diffuse BSDFs (their rows written per hit) under a textured
        # weight, on the sky ball and on the Cornell box's back wall.
        "texture_blend_children-sky": lambda: _sky_ball(
            {"type": "blendbsdf", "weight": checker,
             "a": {"type": "diffuse", "reflectance": bitmap()},
             "b": {"type": "diffuse", "reflectance": {"type": "checkerboard", "color0": [0.9, 0.9, 0.9],
                                                      "color1": [0.05, 0.05, 0.3], "to_uv": {"scale": [8, 4, 1]}}}}),
        "texture_blend_children-cornell_back_wall": lambda: back_wall(
            {"type": "blendbsdf", "weight": 0.35, "a": {"type": "diffuse", "reflectance": bitmap()},
             "b": {"type": "diffuse", "reflectance": checker}}),
        # An alpha cut-out: a mask whose opacity is a texture (its luminance).
        "texture_mask_opacity-sky": lambda: _sky_ball(
            {"type": "mask", "opacity": {"type": "checkerboard", "color0": 1.0, "color1": 0.0, "to_uv": {"scale": 4}},
             "bsdf": BSDFS["diffuse"]}),
    }


# -- reconstruction filters -------------------------------------------------------------------
def _film_cases():
    """Our sampled filters against Mitsuba's splatting, on the Cornell box with its two boxes
    (sharp edges everywhere), compared per 2x2 block (see BLOCK)."""
    cases = {}
    for name, rf in {"gaussian": {"type": "gaussian"}, "gaussian_stddev_0.8": {"type": "gaussian", "stddev": 0.8},
                     "tent_radius_1.5": {"type": "tent", "radius": 1.5}, "box": {"type": "box"}}.items():
        def f(rf=rf):
            d = _cornell(width=24, height=24)
            d["sensor"]["film"]["rfilter"] = dict(rf)
            return d
        cases[f"film-{name}"] = f
    return cases


CASES = {**_bsdf_cases(), **_emitter_cases(), **_sensor_cases(), **_transform_cases(), **_rr_cases(),
         **_texture_cases(), **_film_cases()}
#: Pixel block size of the comparison per case (default 4): the filter cases look at 2x2 blocks,
#: where a wrong filter width shows at every edge.
BLOCK = {name: 2 for name in _film_cases()}


def check(name: str, d: dict, reps: int = REPS, spp: int = SPP) -> mr.Comparison:
    # Seeds of their own per case: cases that share most of a scene (the Cornell box) would
    # otherwise share their noise too, and pass or fail together.
    c = mr.render_both(d, spp, reps, block=BLOCK.get(name, 4), seed0=zlib.crc32(name.encode()) % 100_000 * 64)
    RESULTS[name] = c
    print(f"\n{name}: {c.summary()}; ours {c.info['seconds_ours']:.2f} s, mitsuba {c.info['seconds_ref']:.2f} s")
    n = c.z_blocks.size
    assert c.outlier_fraction(4.0) <= MAX_OUTLIERS_FRAC, (name, c.summary(), n)
    assert c.mean_z2 <= MAX_MEAN_Z2, (name, c.summary())
    assert np.all(np.abs(c.z_global) < 4.0), (name, c.summary())
    return c


#: Cases rendered with more samples (cheap scenes whose mismatch is confined to a few blocks).
#: The anisotropic sphere in the Cornell box reflects the light into fireflies on the walls; at
#: 512 spp its seed-spread variance is itself heavy-tailed (block noise 2.7 % at the case seed,
#: 1.0 % at four others, which pass with max |z| <= 3.3; 4096 spp: max |z| 3.25).
SPP_FACTOR = {"conductor-ply_no_normals_sky": 4, "conductor-ply_face_normals_sky": 4, "roughconductor_aniso-sphere": 4}


@pytest.mark.slow
@pytest.mark.parametrize("name", sorted(CASES))
def test_parity_with_mitsuba(name):
    check(name, CASES[name](), spp=SPP * SPP_FACTOR.get(name, 1))


def test_converter_transforms_match_our_parser():
    """The converter builds Mitsuba transforms with Mitsuba's own chain; both agree on each form."""
    from nlnrc_style.scene.transforms import parse_transform

    forms = [None, {"translate": [1, 2, 3]}, {"scale": 2.0}, {"rotate": {"axis": [1, 1, 0], "angle": 33}},
             [{"translate": [1, 2, 3]}, {"rotate": {"axis": [0, 1, 0], "angle": 90}}, {"scale": [1, 2, 3]}],
             {"lookat": {"origin": [1, 2, 3], "target": [0, 0, 0], "up": [0, 1, 0]}},
             {"matrix": _rot_matrix().tolist()}, _rot_matrix().ravel().tolist()]
    for f in forms:
        m = np.array(mr._to_transform(copy.deepcopy(f)).matrix)
        assert np.allclose(m, parse_transform(f, "t"), atol=1e-6), f


def test_converter_resolves_refs_filenames_and_defaults(tmp_path):
    d = {"type": "scene", "white": {"type": "diffuse", "reflectance": [0.1, 0.2, 0.3]},
         "m": {"type": "obj", "filename": "meshes/torus.obj", "bsdf": {"type": "ref", "id": "white"}},
         "r": {"type": "rectangle", "bsdf": {"type": "roughconductor", "alpha": 0.1}},
         "sensor": {"type": "perspective", "film": {"type": "hdrfilm", "width": 4, "height": 4,
                                                    "rfilter": {"type": "gaussian"}}}}
    out = mr.to_mitsuba(d, base_dir="/some/dir")
    assert "white" not in out and out["m"]["bsdf"] == {"type": "diffuse", "reflectance":
                                                        {"type": "rgb", "value": [0.1, 0.2, 0.3]}}
    assert out["m"]["filename"] == os.path.join("/some/dir", "meshes/torus.obj")
    # Our default distribution, made explicit (Mitsuba's would apply otherwise).
    assert out["r"]["bsdf"]["distribution"] == BSDF_PLUGINS["roughconductor"].params["distribution"].default
    assert out["sensor"]["film"]["rfilter"] == {"type": "gaussian"}
