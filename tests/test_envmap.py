"""The environment map emitter: its file readers, a sampling density that integrates to one and
matches the density of the samples it draws, and clean errors for bad maps. Its agreement with
Mitsuba's ``envmap`` (mapping, interpolation, MIS) is in tests/test_mitsuba_parity.py."""

from __future__ import annotations

import numpy as np
import pytest

from nlnrc_style.errors import ConfigError
from nlnrc_style.scene.emitters import EnvmapEmitter
from nlnrc_style.scene.loader import load_scene_dict, read_environment, read_rgbe
from nlnrc_style.scene.transforms import rotate


def _rgbe_bytes(img: np.ndarray, rle: bool) -> bytes:
    """Encode float RGB (H, W, 3) as Radiance RGBE, flat or with literal-run RLE scanlines."""
    h, w = img.shape[:2]
    m = img.max(axis=-1)
    e = np.where(m > 0, np.floor(np.log2(np.maximum(m, 1e-300))) + 1, 0).astype(np.int32)
    scale = np.where(m > 0, 256.0 / np.ldexp(1.0, e), 0.0)
    px = np.concatenate([np.clip(img * scale[..., None], 0, 255).astype(np.uint8),
                         np.where(m > 0, e + 128, 0).astype(np.uint8)[..., None]], axis=-1)
    out = bytearray(b"#?RADIANCE\nFORMAT=32-bit_rle_rgbe\n\n" + f"-Y {h} +X {w}\n".encode())
    for y in range(h):
        if not rle:
            out += px[y].tobytes()
            continue
        out += bytes([2, 2, w >> 8, w & 255])
        for c in range(4):
            row = px[y, :, c]
            for a in range(0, w, 100):
                chunk = row[a:a + 100]
                out += bytes([len(chunk)]) + chunk.tobytes()
    return bytes(out)


@pytest.mark.parametrize("rle", [False, True])
def test_rgbe_files_read_back_within_their_precision(tmp_path, rle):
    rng = np.random.default_rng(3)
    img = rng.uniform(0.01, 20.0, (5, 130, 3))
    p = tmp_path / "map.hdr"
    p.write_bytes(_rgbe_bytes(img, rle))
    got = read_rgbe(str(p))
    assert got.shape == img.shape
    # 8 bits of mantissa per channel, shared exponent: error <= the pixel's largest channel / 128
    assert np.all(np.abs(got - img) <= img.max(axis=-1, keepdims=True) / 128 + 1e-12)
    assert read_environment(str(p), "k").shape == img.shape


def _sphere_dirs(n, rng):
    z = rng.uniform(-1, 1, n)
    phi = rng.uniform(0, 2 * np.pi, n)
    r = np.sqrt(1 - z * z)
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


@pytest.mark.parametrize("rotated", [False, True])
def test_the_sampling_density_integrates_to_one_and_matches_the_samples(rotated):
    rng = np.random.default_rng(4)
    bm = rng.uniform(0.0, 1.0, (12, 24, 3))
    bm[2:4, 5:8] = 50.0  # a sun
    env = EnvmapEmitter.build(bm, rotate([0.3, 1, 0.2], 40) if rotated else np.eye(4), 2.0)
    # midpoint quadrature of pdf sin(theta) over (theta, phi)
    th = (np.arange(1500) + 0.5) / 1500 * np.pi
    ph = (np.arange(3000) + 0.5) / 3000 * 2 * np.pi
    T, P = np.meshgrid(th, ph, indexing="ij")
    grid = np.stack([np.sin(T) * np.cos(P), np.sin(T) * np.sin(P), np.cos(T)], -1).reshape(-1, 3)
    integral = (env.pdf(grid) * np.sin(T).ravel()).sum() * (np.pi / 1500) * (2 * np.pi / 3000)
    assert integral == pytest.approx(1.0, abs=0.005)
    u = rng.random((200_000, 2))
    ds, ps = env.sample(u)
    np.testing.assert_allclose(np.linalg.norm(ds, axis=1), 1.0, atol=1e-12)
    ok = ps > 0
    assert ok.mean() > 0.999
    np.testing.assert_allclose(env.pdf(ds[ok]), ps[ok], rtol=1e-6)
    # importance: the estimate of the mean radiance from the samples agrees with a uniform one
    lum = np.array([0.212671, 0.715160, 0.072169])
    est_is = ((env.eval(ds[ok]) @ lum) / ps[ok]).mean() / (4 * np.pi)
    est_u = ((env.eval(grid) @ lum) * np.sin(T).ravel()).sum() * (np.pi / 1500) * (2 * np.pi / 3000) / (4 * np.pi)
    assert est_is == pytest.approx(est_u, rel=0.02)


def test_a_constant_map_is_that_constant_everywhere():
    env = EnvmapEmitter.build(np.full((8, 16, 3), 0.25), np.eye(4), 3.0)
    d = _sphere_dirs(1000, np.random.default_rng(5))
    np.testing.assert_allclose(env.eval(d), 0.75, rtol=1e-12)
    np.testing.assert_allclose(env.radiance, 0.75, rtol=1e-12)


def _scene(**sky):
    return {"type": "scene", "cam": {"type": "perspective", "fov": 40, "film": {"type": "hdrfilm", "width": 8}},
            "ball": {"type": "sphere"}, "sky": {"type": "envmap", **sky}}


@pytest.mark.parametrize("sky,match", [
    ({}, r"sky: missing required parameter 'filename' of plugin 'envmap'"),
    ({"filename": "nope.exr"}, r"sky.filename: file not found"),
    ({"filename": "tiny.png"}, r"sky.filename: an environment map needs at least 3 rows and 2 columns"),
    ({"filename": "bad.hdr"}, r"sky.filename: cannot read the environment map .*not a Radiance HDR file"),
    ({"filename": "ok.png", "scale": -1}, r"sky.scale: must be >= 0"),
])
def test_bad_maps_fail_in_one_line(tmp_path, sky, match):
    from PIL import Image

    Image.fromarray(np.zeros((2, 4, 3), np.uint8)).save(tmp_path / "tiny.png")
    Image.fromarray(np.zeros((4, 8, 3), np.uint8)).save(tmp_path / "ok.png")
    (tmp_path / "bad.hdr").write_bytes(b"hello\n\n")
    with pytest.raises(ConfigError, match=match):
        load_scene_dict(_scene(**sky), base_dir=str(tmp_path))
    two = _scene(filename="ok.png")
    two["sky2"] = {"type": "constant"}
    with pytest.raises(ConfigError, match="only one environment emitter"):
        load_scene_dict(two, base_dir=str(tmp_path))
