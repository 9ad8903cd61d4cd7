import os

import numpy as np
import pytest

from nlnrc_style.outputs import MISS_ID, read_exr, write_exr, write_json, write_png


def test_exr_round_trip_with_aovs_and_metadata(tmp_path, rng):
    h, w = 5, 7
    images = {"rgb": rng.random((h, w, 3)).astype(np.float32),
              "albedo": rng.random((h, w, 3)).astype(np.float32),
              "normal": rng.normal(size=(h, w, 3)).astype(np.float32),
              "depth": rng.random((h, w)).astype(np.float32),
              "shape_id": rng.integers(-1, 5, (h, w)).astype(np.int32)}
    # A strided view must be written correctly (the binding ignores strides).
    images["albedo"] = np.ascontiguousarray(np.transpose(rng.random((w, h, 3)), (1, 0, 2))).astype(np.float32)
    path = str(tmp_path / "x.exr")
    write_exr(path, images, {"seed": 42, "spp": 8, "config_hash": "abc"})
    ch, header = read_exr(path)
    assert set(ch) == {"R", "G", "B", "albedo.R", "albedo.G", "albedo.B", "N.X", "N.Y", "N.Z", "Z", "shape_id"}
    assert np.array_equal(np.stack([ch["R"], ch["G"], ch["B"]], -1), images["rgb"])
    assert np.array_equal(ch["albedo.G"], images["albedo"][..., 1])
    assert np.array_equal(ch["N.Z"], images["normal"][..., 2])
    assert np.array_equal(ch["Z"], images["depth"])
    sid = images["shape_id"].astype(np.int64)
    assert np.array_equal(ch["shape_id"].astype(np.int64), np.where(sid < 0, MISS_ID, sid))
    assert header["seed"] == 42 and header["spp"] == 8 and header["config_hash"] == "abc"


def test_writes_are_atomic(tmp_path, monkeypatch):
    path = tmp_path / "r.json"
    write_json(str(path), {"a": 1})
    import json

    def boom(*a, **k):
        raise RuntimeError("disk full")

    monkeypatch.setattr(json, "dump", boom)
    with pytest.raises(RuntimeError):
        write_json(str(path), {"a": 2})
    monkeypatch.undo()
    assert json.loads(path.read_text()) == {"a": 1}  # the old file is intact
    assert sorted(os.listdir(tmp_path)) == ["r.json"]  # no temporary left behind


def test_png_preview_is_srgb(tmp_path):
    from PIL import Image

    rgb = np.zeros((2, 3, 3), np.float32)
    rgb[0, 0] = 1.0
    rgb[0, 1] = 0.5
    rgb[1, 2] = np.nan
    write_png(str(tmp_path / "p.png"), rgb)
    px = np.array(Image.open(tmp_path / "p.png"))
    assert px.shape == (2, 3, 3) and px[0, 0, 0] == 255 and px[0, 1, 0] == 188 and px[1, 2, 0] == 0


def test_written_files_get_the_permissions_of_normal_files(tmp_path):
    """Atomic writes go through a private temporary file; the result follows the umask."""
    old = os.umask(0o022)
    try:
        write_json(str(tmp_path / "a.json"), {"x": 1})
        write_png(str(tmp_path / "a.png"), np.zeros((2, 2, 3), np.float32))
    finally:
        os.umask(old)
    for f in ("a.json", "a.png"):
        assert (os.stat(tmp_path / f).st_mode & 0o777) == 0o644, f
