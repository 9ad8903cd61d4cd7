"""Image-space tone styles (nlnrc_style.styles.tone): the patterns on the lifted coordinate s."""

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.styles import Theta, make_style, style_types
from nlnrc_style.styles.tone import rotate

TONE = ["image_hatching", "image_halftone", "screen_tone", "image_cel"]


def mk(**d):
    return make_style(d, "styles.t")


def th(s):
    return Theta(len(s), {"lifted_s": s})


def grey(delta):
    """Grey radiance of darkness delta (Rec. 709 weights sum to 1, up to rounding)."""
    return np.repeat((1.0 - np.asarray(delta, dtype=np.float64))[:, None], 3, axis=1)


def rot(s, angle_deg):
    """s rotated by +angle in image space (the inverse of tone.rotate)."""
    return rotate(s, -angle_deg)


def uniform_s(n, size=512.0, seed=0):
    return np.random.default_rng(seed).uniform(0.0, size, (n, 2))


def test_the_tone_styles_are_registered_read_lifted_s_and_cite_llat():
    for name in TONE:
        assert name in style_types()
        s = mk(type=name)
        assert s.required_fields() == {"lifted_s"}
        assert "West, Mukherjee and Yue 2026 (Lifting Lines and Tone), S2" in s.citation
        I = np.random.default_rng(1).random((50, 3))
        out = s(I, th(uniform_s(50)))
        assert out.shape == (50, 3) and out.dtype == np.float64 and np.all(np.isfinite(out))
    assert "THEORY 4.4" in mk(type="image_hatching").citation and "THEORY 4.4" in mk(type="image_halftone").citation


# -- hatching ----------------------------------------------------------------------------------


def test_hatching_draws_nothing_below_every_threshold_and_strokes_at_full_darkness():
    g = mk(type="image_hatching")  # default thresholds 0.3, 0.6, 0.85
    s = uniform_s(20000)
    I = grey(np.full(len(s), 0.25))
    assert np.array_equal(g(I, th(s)), I)  # paper null: exactly I
    dark = g.mask(np.ones(len(s)), s)
    assert 0.3 < dark.mean() < 0.9  # not vacuous: strokes appear when dark


def test_a_hatching_layer_inks_where_the_formula_says():
    angle, period, phase, width = 30.0, 6.0, 0.2, 0.4
    g = mk(type="image_hatching", layers=[{"angle_deg": angle, "period": period, "phase": phase,
                                           "threshold": 0.0, "width": width}])
    rng = np.random.default_rng(2)
    t = np.linspace(0.0, 600.0, 200001)  # 100 periods along u
    perp = rng.uniform(-300.0, 300.0, len(t))  # position along the strokes: irrelevant
    a = np.deg2rad(angle)
    s = t[:, None] * np.array([np.cos(a), np.sin(a)]) + perp[:, None] * np.array([-np.sin(a), np.cos(a)])
    inked = g.mask(np.ones(len(t)), s)
    assert abs(inked.mean() - width) < 2e-3
    ph = np.mod(t / period + phase, 1.0)
    clear = (np.abs(ph - width) > 1e-6) & (ph > 1e-6) & (ph < 1 - 1e-6)  # away from the stroke edges
    assert np.array_equal(inked[clear], (ph < width)[clear])
    # grow: half-way from the threshold to full darkness, half the width.
    half = mk(type="image_hatching", layers=[{"angle_deg": angle, "period": period, "threshold": 0.4, "width": width}])
    assert abs(half.mask(np.full(len(t), 0.7), s).mean() - width / 2) < 2e-3
    assert not half.mask(np.full(len(t), 0.4), s).any()  # delta must exceed tau
    fixed = mk(type="image_hatching", grow=False,
               layers=[{"angle_deg": angle, "period": period, "threshold": 0.4, "width": width}])
    assert abs(fixed.mask(np.full(len(t), 0.45), s).mean() - width) < 2e-3
    assert not fixed.mask(np.full(len(t), 0.4), s).any()  # at tau: no ink even at a fixed width


def test_rotating_s_by_the_layer_angle_moves_the_pattern_with_it():
    layer = {"period": 7.0, "phase": 0.1, "threshold": 0.0, "width": 0.3}
    g0 = mk(type="image_hatching", layers=[{**layer, "angle_deg": 0.0}])
    ga = mk(type="image_hatching", layers=[{**layer, "angle_deg": 37.0}])
    s = uniform_s(50000, seed=3)
    d = np.ones(len(s))
    assert np.mean(ga.mask(d, rot(s, 37.0)) == g0.mask(d, s)) > 0.999
    assert np.mean(ga.mask(d, s) == g0.mask(d, s)) < 0.8  # the angle matters


# -- halftone ----------------------------------------------------------------------------------


@pytest.mark.parametrize("angle", [0.0, 45.0, 17.0])
def test_halftone_inked_fraction_equals_darkness(angle):
    g = mk(type="image_halftone", angle_deg=angle, period=8.0)
    s = uniform_s(400000, seed=4)
    for delta in (0.1, 0.3, 0.5, 0.7):
        assert abs(g.mask(np.full(len(s), delta), s).mean() - delta) < 0.02, delta


def test_halftone_coverage_is_monotone_and_overlapping_dots_are_united():
    s = uniform_s(200000, seed=5)
    g = mk(type="image_halftone", period=8.0)
    deltas = np.linspace(0.0, 1.0, 21)
    masks = [g.mask(np.full(len(s), d), s) for d in deltas]
    for lo, hi in zip(masks, masks[1:], strict=False):
        assert not np.any(lo & ~hi)  # pointwise monotone
    # At delta = 1, r = p / sqrt(pi) > p / 2: the dots overlap their 4 neighbours (lenses), none 3 at once.
    r = 1.0 / np.sqrt(np.pi)
    lens = 2 * r * r * np.arccos(1 / (2 * r)) - 0.5 * np.sqrt(4 * r * r - 1)
    assert abs(masks[-1].mean() - (np.pi * r * r - 2 * lens)) < 3e-3
    full = mk(type="image_halftone", period=8.0, gain=1.3)  # gain^2 > pi / 2: the corners are covered
    assert full.mask(np.ones(len(s)), s).all()


def test_halftone_angle_rotates_the_grid():
    p = 8.0
    ij = np.stack(np.meshgrid(np.arange(-20, 21), np.arange(-20, 21)), -1).reshape(-1, 2) * p
    small = np.full(len(ij), 0.02)
    g45 = mk(type="image_halftone", period=p, angle_deg=45.0)
    g0 = mk(type="image_halftone", period=p, angle_deg=0.0)
    assert g0.mask(small, ij).all() and g45.mask(small, rot(ij, 45.0)).all()  # dots on the rotated centres
    assert g45.mask(small, ij).mean() < 0.1  # not on the unrotated ones
    s = uniform_s(50000, seed=6)
    d = np.full(len(s), 0.4)
    assert np.mean(g45.mask(d, rot(s, 45.0)) == g0.mask(d, s)) > 0.999


# -- screen tone -------------------------------------------------------------------------------

TONES = [{"threshold": 0.3, "period": 8.0, "radius": 1.6, "angle_deg": 45.0},
         {"threshold": 0.55, "period": 6.0, "radius": 2.2, "angle_deg": 15.0},
         {"threshold": 0.8, "period": 5.0, "radius": 2.0, "angle_deg": 75.0}]


def test_screen_tone_no_ink_at_or_below_the_first_threshold():
    g = mk(type="screen_tone", tones=TONES)
    s = uniform_s(20000, seed=7)
    for delta in (0.0, 0.2, 0.29):
        I = grey(np.full(len(s), delta))
        assert not g.mask(g.darkness(I), s).any()
        assert np.array_equal(g(I, th(s)), I)
    assert not g.mask(np.full(len(s), 0.3), s).any()  # delta must exceed the threshold
    assert g.mask(np.full(len(s), 0.31), s).any()


def test_screen_tone_dots_have_a_constant_size_inside_a_tone():
    g = mk(type="screen_tone", tones=TONES)
    s = uniform_s(200000, seed=8)
    first = [g.mask(np.full(len(s), d), s) for d in (0.31, 0.4, 0.54)]
    assert all(np.array_equal(first[0], m) for m in first[1:])
    assert abs(first[0].mean() - np.pi * 1.6 ** 2 / 8.0 ** 2) < 3e-3
    # A halftone's dots grow over the same range of darkness.
    h = mk(type="image_halftone", period=8.0)
    assert h.mask(np.full(len(s), 0.54), s).mean() > h.mask(np.full(len(s), 0.31), s).mean() + 0.1


def test_screen_tone_takes_the_darkest_tone_whose_threshold_delta_exceeds():
    g = mk(type="screen_tone", tones=TONES)
    delta = np.array([0.1, 0.3, 0.31, 0.55, 0.56, 0.8, 0.9, 1.0])
    assert g.tone_index(delta).tolist() == [-1, -1, 0, 0, 1, 1, 2, 2]
    s = uniform_s(100000, seed=9)
    d = np.full(len(s), 0.9)
    alone = [mk(type="screen_tone", tones=[{**t, "threshold": 0.0}]).mask(d, s) for t in TONES]
    assert np.array_equal(g.mask(d, s), alone[2])
    assert not np.array_equal(alone[1], alone[2])
    # A mix of darknesses: each vertex follows its own tone.
    dm = np.random.default_rng(10).choice([0.2, 0.4, 0.7, 0.9], len(s))
    want = np.select([dm == 0.4, dm == 0.7, dm == 0.9], alone, False)
    assert np.array_equal(g.mask(dm, s), want)


# -- image cel ---------------------------------------------------------------------------------


def test_image_cel_without_gradient_is_the_library_cel():
    rng = np.random.default_rng(11)
    I = rng.random((5000, 3)) * 1.2
    I[:10] = 0.0
    I[10:20] = 0.3  # on a threshold
    s = uniform_s(len(I), seed=12)
    bands = {"thresholds": [0.3, 0.6], "levels": [0.1, 0.5, 0.9]}
    assert np.array_equal(mk(type="image_cel", **bands)(I, th(s)), mk(type="cel", **bands)(I, Theta(len(I), {})))


def test_image_cel_gradient_moves_the_band_boundary_across_the_image():
    # Threshold 0.45 + 0.4 (x / W - 0.5): u = 0.5 is in the upper band left of x / W = 0.625.
    g = mk(type="image_cel", thresholds=[0.45], levels=[0.2, 0.8], gradient=[0.4, 0.0])
    x = np.linspace(0.0, 512.0, 1025)
    x = x[np.abs(x - 320.0) > 1e-9]
    y = np.random.default_rng(13).uniform(0, 512, len(x))
    I = np.full((len(x), 3), 0.5)
    out = g(I, th(np.stack([x, y], 1)))
    assert np.allclose(out[x < 320.0], 0.8) and np.allclose(out[x > 320.0], 0.2)
    g.set_resolution(1024)  # the gradient is per image width: the boundary moves to x = 640
    out2 = g(I, th(np.stack([2 * x, y], 1)))
    assert np.array_equal(out, out2)
    # Along y: gradient (0, -0.4) raises the threshold toward the top (y = 0).
    gy = mk(type="image_cel", thresholds=[0.45], levels=[0.2, 0.8], gradient=[0.0, -0.4])
    outy = gy(I, th(np.stack([y * 0 + 100.0, x], 1)))
    assert np.allclose(outy[x < 192.0], 0.2) and np.allclose(outy[x > 192.0], 0.8)


def test_image_cel_wave_offsets_the_threshold_sinusoidally():
    g = mk(type="image_cel", thresholds=[0.5], levels=[0.2, 0.8],
           wave={"amplitude": 0.1, "period": 64.0, "angle_deg": 90.0})
    y = np.array([16.0, 48.0, 16.0 + 64.0, 48.0 + 128.0])
    s = np.stack([np.full(4, 200.0), y], 1)
    I = np.full((4, 3), 0.55)  # above 0.5 - 0.1, below 0.5 + 0.1
    assert np.allclose(g(I, th(s))[:, 0], [0.2, 0.8, 0.2, 0.8])
    assert np.allclose(g.offset(s), [0.1, -0.1, 0.1, -0.1])


# -- resolution and output ---------------------------------------------------------------------


@pytest.mark.parametrize("name, extra", [("image_hatching", {}), ("image_halftone", {}), ("screen_tone", {}),
                                         ("image_cel", {"gradient": [0.3, -0.2],
                                                        "wave": {"amplitude": 0.05, "period": 40.0}})])
def test_the_look_is_resolution_independent(name, extra):
    rng = np.random.default_rng(14)
    s = uniform_s(30000, seed=15)
    I = rng.random((len(s), 3))
    a = mk(type=name, reference_width=256, **extra)
    assert a.image_width == 256
    want = a(I, th(s))
    b = mk(type=name, reference_width=256, **extra)
    b.set_resolution(512)
    assert b.length_scale == 2.0
    assert np.array_equal(b(I, th(2 * s)), want)
    assert not np.array_equal(b(I, th(s)), want)  # the resolution matters


def test_paper_ink_and_multiply():
    s = uniform_s(20000, seed=16)
    I = np.random.default_rng(17).random((len(s), 3)) * 0.4  # dark: hatched
    g = mk(type="image_hatching", ink=[0.9, 0.1, 0.1])
    inked = g.mask(g.darkness(I), s)
    assert 0.2 < inked.mean() < 0.95
    out = g(I, th(s))
    assert np.array_equal(out[~inked], I[~inked])
    assert np.all(out[inked] == [0.9, 0.1, 0.1])
    paper = mk(type="image_halftone", paper=[1.0, 1.0, 0.9], ink=[0.0, 0.0, 0.0])
    ink2 = paper.mask(paper.darkness(I), s)
    out2 = paper(I, th(s))
    assert np.all(out2[~ink2] == [1.0, 1.0, 0.9]) and np.all(out2[ink2] == 0.0)
    mul = mk(type="screen_tone", mode="multiply", strength=0.75)
    ink3 = mul.mask(mul.darkness(I), s)
    assert ink3.any() and (~ink3).any()
    out3 = mul(I, th(s))
    assert np.array_equal(out3[~ink3], I[~ink3]) and np.allclose(out3[ink3], 0.25 * I[ink3])


@pytest.mark.parametrize("d, key, match", [
    ({"type": "image_hatching", "layers": [{"period": -1.0}]}, "styles.t.layers[0].period", "greater than 0"),
    ({"type": "image_hatching", "layers": [{"perod": 6.0}]}, "styles.t.layers[0].perod", "unknown key"),
    ({"type": "image_hatching", "layers": []}, "styles.t.layers", "at least 1"),
    ({"type": "image_halftone", "period": 0}, "styles.t.period", "greater than 0"),
    ({"type": "image_halftone", "spacing": 8}, "styles.t.spacing", "unknown key"),
    ({"type": "screen_tone", "tones": [TONES[1], TONES[0]]}, "styles.t.tones", "thresholds must increase"),
    ({"type": "screen_tone", "tones": [{**TONES[0], "radius": -2}]}, "styles.t.tones[0].radius", "greater than 0"),
    ({"type": "image_cel", "thresholds": [0.6, 0.3], "levels": [0, 1, 2]}, "styles.t.thresholds", "must increase"),
    ({"type": "image_cel", "thresholds": [0.3], "levels": [0.1, 0.5, 0.9]}, "styles.t.levels", "2 entries"),
    ({"type": "image_cel", "wave": {"period": -3}}, "styles.t.wave.period", "greater than 0"),
    ({"type": "image_hatching", "mode": "multiply", "paper": [1, 1, 1]}, "styles.t.paper", "mode 'replace' only"),
    ({"type": "image_halftone", "reference_width": 0}, "styles.t.reference_width", "greater than or equal to 1"),
])
def test_bad_params_raise_a_config_error_naming_the_key(d, key, match):
    with pytest.raises(ConfigError, match=match) as e:
        make_style(d, "styles.t")
    assert e.value.key == key


def test_bad_resolution_and_bad_lifted_s_are_refused():
    g = mk(type="image_halftone")
    for w in (0, -5, 2.5, True):
        with pytest.raises(ValueError, match="image width"):
            g.set_resolution(w)
    with pytest.raises(ValueError, match="lifted_s has shape"):
        g(np.zeros((4, 3)), th(np.zeros((3, 2))))
