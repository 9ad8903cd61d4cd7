"""The camera's field of view for every ``fov_axis`` on non-square films (landscape and
portrait), against Mitsuba 3's perspective sensor.

MITSUBA holds, for each case, Mitsuba's camera-space ray direction through the top-left film
corner as (x / z, y / z) (recorded from ``sensor.sample_ray`` with Mitsuba 3.9 scalar_rgb), so
the check runs without Mitsuba; with it installed, rays through corners and inner points of a
posed camera are compared with Mitsuba's directly.
"""

import numpy as np
import pytest

from nlnrc_style.scene.camera import Camera
from nlnrc_style.scene.loader import load_scene_dict
from nlnrc_style.scene.transforms import look_at

FOV = 50.0
FILMS = ((64, 36), (30, 50))
AXES = ("x", "y", "smaller", "larger", "diagonal", None)  # None: no fov given (Mitsuba's 50 mm lens)

MITSUBA = {
    ((64, 36), "x"): (0.466308, 0.262298),
    ((64, 36), "y"): (0.828991, 0.466308),
    ((64, 36), "smaller"): (0.828991, 0.466308),
    ((64, 36), "larger"): (0.466308, 0.262298),
    ((64, 36), "diagonal"): (0.406422, 0.228613),
    ((64, 36), None): (0.377101, 0.212119),
    ((30, 50), "x"): (0.466308, 0.777179),
    ((30, 50), "y"): (0.279785, 0.466308),
    ((30, 50), "smaller"): (0.466308, 0.777179),
    ((30, 50), "larger"): (0.279785, 0.466308),
    ((30, 50), "diagonal"): (0.239913, 0.399855),
    ((30, 50), None): (0.222605, 0.371008),
}
CASES = [(f, a) for f in FILMS for a in AXES]
POINTS = [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0), (0.5, 0.5), (0.25, 0.8)]


def _sensor(film, axis, to_world=None):
    d = {"type": "perspective", "film": {"type": "hdrfilm", "width": film[0], "height": film[1]}}
    if axis is not None:
        d.update(fov=FOV, fov_axis=axis)
    if to_world is not None:
        d["to_world"] = to_world
    return d


def _our_camera(film, axis, to_world=None):
    """Our camera as the scene loader builds it from the same sensor dict."""
    s = load_scene_dict({"type": "scene", "cam": _sensor(film, axis, to_world), "ball": {"type": "sphere"}})
    return s.camera


@pytest.mark.parametrize("film,axis", CASES)
def test_field_of_view_matches_mitsuba(film, axis):
    cam = _our_camera(film, axis)
    _, d, _ = cam.generate_rays(np.array([0.0]), np.array([0.0]), None)
    assert np.allclose([d[0, 0] / d[0, 2], d[0, 1] / d[0, 2]], MITSUBA[(film, axis)], atol=2e-6)
    # The corners are symmetric: the film spans [-tan_x, tan_x] x [-tan_y, tan_y].
    _, d, _ = cam.generate_rays(np.array([1.0, 0.5]), np.array([1.0, 0.5]), None)
    assert np.allclose(d[0, :2] / d[0, 2], -np.array(MITSUBA[(film, axis)]), atol=2e-6)
    assert np.allclose(d[1], [0, 0, 1])


def test_axis_choice_follows_the_aspect():
    """'smaller' / 'larger' pick y / x on a landscape film and x / y on a portrait one."""
    for film in FILMS:
        landscape = film[0] > film[1]
        assert MITSUBA[(film, "smaller")] == MITSUBA[(film, "y" if landscape else "x")]
        assert MITSUBA[(film, "larger")] == MITSUBA[(film, "x" if landscape else "y")]
    t = np.tan(np.radians(FOV) / 2)
    cam = Camera(np.eye(4), 64, 36, FOV, "diagonal")
    assert np.hypot(cam.tan_x, cam.tan_y) == pytest.approx(t)  # the diagonal spans the fov


@pytest.mark.parametrize("film,axis", CASES)
def test_rays_match_mitsubas_sensor(film, axis):
    mi = pytest.importorskip("mitsuba")
    mi.set_variant("scalar_rgb")
    pose = {"origin": [1.0, 2.0, 3.0], "target": [0.0, 0.5, 0.0], "up": [0.0, 1.0, 0.0]}
    sensor = mi.load_dict(_sensor(film, axis, mi.ScalarTransform4f().look_at(**pose)))
    cam = _our_camera(film, axis, {"lookat": pose})
    assert np.allclose(cam.to_world, look_at(**pose))
    fx, fy = (np.array(v) for v in zip(*POINTS, strict=True))
    o, d, _ = cam.generate_rays(fx, fy, None)
    for i, (x, y) in enumerate(POINTS):
        ray, _ = sensor.sample_ray(0.0, 0.5, mi.ScalarPoint2f(x, y), mi.ScalarPoint2f(0.5, 0.5))
        assert np.allclose(d[i], np.array(ray.d), atol=1e-6), (x, y)
        assert np.allclose(o[i], np.array(ray.o), atol=1e-5), (x, y)  # both start at near_clip
    ray, _ = mi.load_dict(_sensor(film, axis)).sample_ray(0.0, 0.5, mi.ScalarPoint2f(0, 0), mi.ScalarPoint2f(0.5, 0.5))
    rd = np.array(ray.d)
    assert np.allclose(MITSUBA[(film, axis)], rd[:2] / rd[2], atol=2e-6)  # the recorded values are Mitsuba's


def test_orthographic_rays_are_parallel_from_the_scaled_near_plane_and_project_back():
    """Mitsuba's orthographic camera: rays along to_world's +z from camera (x, y) in [-1, 1] x
    [-1/aspect, 1/aspect] (scaled by to_world) on the near plane; project() inverts it."""
    tw = look_at(np.array([0.0, 1.0, 5.0]), np.array([0.0, 0.0, 0.0]), np.array([0.0, 1.0, 0.0])) @ np.diag(
        [2.0, 2.0, 1.0, 1.0])
    s = load_scene_dict({"type": "scene", "cam": {"type": "orthographic", "near_clip": 0.5, "to_world": tw.tolist(),
                                                  "film": {"type": "hdrfilm", "width": 40, "height": 20}},
                         "ball": {"type": "sphere"}})
    cam = s.camera
    fx, fy = np.array([0.0, 1.0, 0.5, 0.25]), np.array([0.0, 1.0, 0.5, 0.8])
    o, d, tmax = cam.generate_rays(fx, fy, None)
    fwd = tw[:3, 2] / np.linalg.norm(tw[:3, 2])
    np.testing.assert_allclose(d, np.tile(fwd, (4, 1)), atol=1e-12)
    local = (np.linalg.inv(tw) @ np.c_[o, np.ones(4)].T).T[:, :3]
    np.testing.assert_allclose(local[:, 0], 1.0 - 2.0 * fx, atol=1e-12)
    np.testing.assert_allclose(local[:, 1], (1.0 - 2.0 * fy) / 2.0, atol=1e-12)
    np.testing.assert_allclose(local[:, 2], 0.5, atol=1e-12)
    np.testing.assert_allclose(tmax, 10000.0 - 0.5)
    np.testing.assert_allclose(cam.project(o + 3.0 * d), np.c_[fx * 40, fy * 20], atol=1e-9)
    with pytest.raises(Exception, match="unknown parameter 'fov' of plugin 'orthographic'"):
        load_scene_dict({"type": "scene", "cam": {"type": "orthographic", "fov": 30}, "ball": {"type": "sphere"}})


@pytest.mark.parametrize("kind", ["perspective", "thinlens", "orthographic"])
def test_a_crop_window_sees_the_full_films_rays(kind):
    """A crop window's camera traces, through each of its film points, the full film's ray
    through the same point (the image is the window's size), and projects points back to the
    window's pixels."""
    to_world = look_at([0.3, 1.0, 4.0], [0.0, 0.2, 0.0], [0.0, 1.0, 0.0])
    kw = dict(aperture_radius=0.1, focus_distance=3.0) if kind == "thinlens" else {}
    full = Camera(to_world, 64, 48, 40.0, "x", ortho=kind == "orthographic", **kw)
    crop = Camera(to_world, 64, 48, 40.0, "x", ortho=kind == "orthographic", crop=(30, 8, 24, 16), **kw)
    assert (crop.width, crop.height) == (24, 16)
    rng = np.random.default_rng(4)
    fx, fy = rng.random(50), rng.random(50)
    lens = rng.random((50, 2))
    o1, d1, _ = crop.generate_rays(fx, fy, lens)
    o2, d2, _ = full.generate_rays((30 + fx * 24) / 64, (8 + fy * 16) / 48, lens)
    np.testing.assert_allclose(d1, d2, atol=1e-12)
    # The rays are the same lines (their starts on the near plane differ by up to near_clip x
    # the crop's skew: see nlnrc_style.scene.camera).
    dist = np.linalg.norm(np.cross(o1 - o2, d2), axis=1)
    assert dist.max() < 1e-9
    if kind != "thinlens":
        p = o2 + 2.5 * d2
        np.testing.assert_allclose(crop.project(p), np.stack([fx * 24, fy * 16], 1), atol=1e-9)


@pytest.mark.parametrize("film, msg", [
    ({"crop_offset_x": 60, "crop_width": 8}, r"film.crop_width: the crop window \(width 8 from 60\) leaves the film"),
    ({"crop_offset_y": 50}, r"film.crop_offset_y: the crop window \(height 48 from 50\) leaves the film"),
    ({"crop_width": 0}, r"film.crop_width: must be >= 1"),
])
def test_a_bad_crop_window_fails_in_one_line(film, msg):
    from nlnrc_style.errors import ConfigError

    d = {"type": "scene", "s": {"type": "sphere"},
         "cam": {"type": "perspective", "film": {"type": "hdrfilm", "width": 64, "height": 48, **film}}}
    with pytest.raises(ConfigError, match=msg):
        load_scene_dict(d)
