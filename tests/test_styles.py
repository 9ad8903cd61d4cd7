"""Style library: formulas on constructed inputs, contract, config errors."""

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.styles import THETA_FIELDS, Theta, luminance, make_style, style_types


def th(n, **f):
    return Theta(n, f)


def test_every_style_cites_its_source_and_returns_rgb():
    I = np.random.default_rng(0).random((7, 3)) * 1.5
    t = th(7, position=np.random.default_rng(1).random((7, 3)), depth=np.zeros(7, int),
           lifted_s=np.random.default_rng(2).random((7, 2)) * 512)  # the image-space tone styles read it
    # The library's styles: test modules register probes of their own.
    # Feature lines need at least one line type; the rest build from their defaults.
    minimal = {"feature_lines": {"types": [{}]}}
    made = {n: make_style({"type": n, **minimal.get(n, {})}, "styles.x") for n in style_types()}
    library = [n for n, s in made.items() if type(s).__module__.startswith("nlnrc_style.")]
    assert len(library) >= 13
    for name in library:
        s = made[name]
        assert s.citation, name
        assert set(s.required_fields()) <= set(THETA_FIELDS)
        if s.vertex_test:
            continue  # a test decides at a vertex (tests/test_lines.py), it maps no radiance
        out = s(I, t)
        assert out.shape == (7, 3) and np.all(np.isfinite(out)), name
        assert set(s.required_fields()) <= set(THETA_FIELDS)


def test_identity_and_gamma_and_tiedye():
    I = np.array([[0.25, 1.0, 4.0]])
    assert np.array_equal(make_style({"type": "identity"}, "s")(I, th(1)), I)
    assert np.allclose(make_style({"type": "gamma", "gamma": 2.0}, "s")(I, th(1)), [[0.5, 1.0, 2.0]])
    td = make_style({"type": "tiedye", "frequency": 0.5}, "s")
    assert np.allclose(td(np.array([[0.0, 1.0, 2.0]]), th(1)), [[0.0, 1.0, 0.0]])


def test_cel_scales_colour_to_the_band_level():
    s = make_style({"type": "cel", "thresholds": [0.5], "levels": [0.2, 0.9]}, "s")
    I = np.array([[0.3, 0.3, 0.3], [0.6, 0.9, 0.6], [0.0, 0.0, 0.0], [0.1, 0.2, 0.3]])
    out = s(I, th(4))
    assert np.allclose(out[0], 0.2) and np.allclose(out[2], 0.0)
    assert np.allclose(out[1].mean(), 0.9) and np.allclose(out[1] / out[1].sum(), I[1] / I[1].sum())
    assert np.allclose(out[3].mean(), 0.2)


def test_toon_quantises_luminance_and_keeps_hue():
    s = make_style({"type": "toon", "width": 0.5}, "s")
    I = np.array([[1.2, 1.2, 1.2], [3.0, 1.5, 0.3]])
    out = s(I, th(2))
    assert np.allclose(luminance(out[:1]), 1.0)
    assert np.allclose(luminance(out[1:]), np.floor(luminance(I[1:]) / 0.5) * 0.5)
    assert np.allclose(out[1] / out[1].sum(), I[1] / I[1].sum())


def test_ramp_interpolates_stops():
    s = make_style({"type": "ramp", "stops": [[0, [0, 0, 0]], [0.5, [1, 0, 0]], [1, [1, 1, 1]]]}, "s")
    out = s(np.array([[0.25] * 3, [0.75] * 3, [5.0] * 3, [0.0] * 3]), th(4))
    assert np.allclose(out, [[0.5, 0, 0], [1, 0.5, 0.5], [1, 1, 1], [0, 0, 0]])


def test_saturation_follows_hsv_power():
    s = make_style({"type": "saturation", "power": 2.0}, "s")
    out = s(np.array([[1.0, 0.5, 0.5]]), th(1))  # V = 1, S = 0.5 -> 0.25
    assert np.allclose(out, [[1.0, 0.75, 0.75]])


def test_hatching_draws_only_dark_layers_in_stroke_bands():
    s = make_style({"type": "hatching", "grow": False, "ink": [0, 0, 0], "paper": [1, 1, 1],
                    "layers": [{"direction": [1, 0, 0], "period": 1.0, "threshold": 0.5, "width": 0.25}]}, "s")
    pos = np.array([[0.1, 0, 0], [0.6, 0, 0], [0.1, 0, 0], [2.1, 5, 7]])
    I = np.array([[0.1] * 3, [0.1] * 3, [0.9] * 3, [0.1] * 3])
    out = s(I, th(4, position=pos))
    assert np.allclose(out[:, 0], [0, 1, 1, 0])  # stroke; gap; too bright; periodic stroke


def test_halftone_dots_grow_with_darkness():
    s = make_style({"type": "halftone", "spacing": 1.0, "radius": 1.0, "dark_tone": 0.0}, "s")
    pos = np.array([[0.3, 0.0, 0.0]] * 3)
    I = np.array([[0.05] * 3, [0.5] * 3, [0.9] * 3])  # radius 0.475, 0.25, 0.05
    out = s(I, th(3, position=pos))
    assert out[0, 0] == 0.0 and out[1, 0] == 0.5 and out[2, 0] == 0.9


def test_palette_and_eightbit_quantise():
    p = make_style({"type": "palette", "colors": [[0, 0, 0], [1, 0, 0]]}, "s")
    out = p(np.array([[0.9, 0.1, 0.1], [0.01, 0.01, 0.01]]), th(2, depth=np.array([0, 0])))
    assert np.allclose(out, [[1, 0, 0], [0, 0, 0]])
    deep = p(np.array([[0.45, 0.05, 0.05]]), th(1, depth=np.array([2])))
    assert np.allclose(luminance(deep), luminance(np.array([[0.45, 0.05, 0.05]])))
    e = make_style({"type": "eightbit", "levels": [2, 2, 2]}, "s")
    assert np.allclose(e(np.array([[0.9, 0.1, 0.3]]), th(1)), [[1, 0, 1]])


def test_gooch_blends_cool_to_warm():
    g = make_style({"type": "gooch", "cool": [0, 0, 1], "warm": [1, 1, 0]}, "s")
    out = g(np.array([[0.0] * 3, [1.0] * 3, [0.5] * 3]), th(3))
    assert np.allclose(out, [[0, 0, 1], [1, 1, 0], [0.5, 0.5, 0.5]])


def test_indirect_scale_normalises_at_depth_only():
    s = make_style({"type": "cel", "thresholds": [0.5], "levels": [0.2, 0.9], "indirect_scale": 10.0}, "s")
    assert "depth" in s.required_fields()
    I = np.array([[3.0] * 3, [3.0] * 3])
    out = s(I, th(2, depth=np.array([0, 1])))
    assert np.allclose(out[0], 0.9) and np.allclose(out[1], 2.0)  # 10 * cel(0.3)


def test_theta_refuses_undeclared_fields():
    t = th(2, depth=np.zeros(2))
    with pytest.raises(AttributeError, match="not declared"):
        _ = t.position


@pytest.mark.parametrize("d, match", [
    ({"type": "nope"}, r"styles.x.type: unknown style type 'nope' \(allowed: cel"),
    ({"type": "cel", "thresholds": [0.5, 0.2], "levels": [1, 2, 3]}, "thresholds must increase"),
    ({"type": "toon", "width": -1}, r"styles.x.width: Input should be greater than 0, got -1"),
    ({"type": "ramp", "color": 1}, r"styles.x.color: unknown key 'color' \(allowed: indirect_scale, stops"),
    ({"cel": 1}, "expected a style object"),
])
def test_style_config_errors(d, match):
    with pytest.raises(ConfigError, match=match):
        make_style(d, "styles.x")


def test_ramp_smoothstep_at_known_points():
    s = make_style({"type": "ramp", "smooth": True, "stops": [[0, [0, 0, 0]], [0.5, [1, 0, 0]], [1, [1, 1, 1]]]}, "s")
    # Grey inputs: luminance = the value. Segment parameter t -> 3t^2 - 2t^3.
    out = s(np.array([[0.125] * 3, [0.25] * 3, [0.375] * 3, [0.5] * 3, [0.875] * 3]), th(5))
    assert np.allclose(out[:, 0], [0.15625, 0.5, 0.84375, 1.0, 1.0])
    assert np.allclose(out[:, 1], [0.0, 0.0, 0.0, 0.0, 0.84375]) and np.allclose(out[:, 1], out[:, 2])
    lin = make_style({"type": "ramp", "stops": [[0, [0, 0, 0]], [1, [1, 1, 1]]]}, "s")
    assert np.allclose(lin(np.array([[0.25] * 3]), th(1)), 0.25)  # without smooth: linear


def test_hatching_strokes_grow_with_darkness_at_known_phases():
    s = make_style({"type": "hatching", "grow": True, "ink": [0, 0, 0], "paper": [1, 1, 1],
                    "layers": [{"direction": [1, 0, 0], "period": 1.0, "phase": 0.5, "threshold": 0.5,
                                "width": 0.4}]}, "s")
    # Darkness 1 - lum; stroke width 0.4 * (dark - 0.5) / 0.5: lum 0 -> 0.4, lum 0.25 -> 0.2, lum 0.4 -> 0.08.
    # Phase frac(x + 0.5): x = 0.6 -> 0.1, x = 0.8 -> 0.3, x = 2.55 -> 0.05, x = -0.35 -> 0.15.
    x = np.array([0.6, 0.8, 0.6, 0.8, 2.55, -0.35, -0.35])
    lum = np.array([0.0, 0.0, 0.25, 0.25, 0.4, 0.4, 0.0])
    out = s(np.repeat(lum[:, None], 3, 1), th(7, position=np.stack([x, 0 * x, 0 * x], 1)))
    assert np.array_equal(out[:, 0], [0, 0, 0, 1, 0, 1, 0])
    fixed = make_style({"type": "hatching", "grow": False, "ink": [0, 0, 0], "paper": [1, 1, 1],
                        "layers": [{"direction": [1, 0, 0], "period": 1.0, "phase": 0.5, "threshold": 0.5,
                                    "width": 0.4}]}, "s")
    assert fixed(np.array([[0.4] * 3]), th(1, position=np.array([[-0.35, 0, 0]])))[0, 0] == 0  # full width


def test_depth_scaled_scalar_and_taylor_match_the_style():
    g = make_style({"type": "gamma", "gamma": 2.2, "indirect_scale": 4.0}, "s")
    x = np.array([0.5, 2.0, 7.0])
    for depth in (0, 2):
        direct = g(np.repeat(x[:, None], 3, 1), th(3, depth=np.full(3, depth)))[:, 0]
        assert np.allclose(g.scalar_at(depth)(x), direct)
    # Taylor coefficients of s h(x / s) about b: the series reproduces it near b.
    b, dx = 2.0, 0.3
    a = g.taylor_at(1)(np.array(b), 12)
    assert np.isclose(sum(a[k] * dx**k for k in range(13)), g.scalar_at(1)(b + dx), rtol=1e-9)
