"""Non-finite values never reach an image or a report."""

import json

import numpy as np

from nlnrc_style.film import Film
from nlnrc_style.outputs import write_json


def test_pixels_beyond_float32_are_zeroed_and_counted():
    f = Film(2, 1, 1)
    z = np.zeros((2, 3))
    f.add(0, np.array([[1e39, 0.0, 0.0], [0.5, 0.25, 1.0]]), z, z, np.zeros(2), np.zeros(2, np.int64))
    img = f.images()
    assert f.nonfinite_pixels == 1
    assert np.all(np.isfinite(img["rgb"])) and np.all(img["rgb"][0, 0] == 0)
    assert np.allclose(img["rgb"][0, 1], [0.5, 0.25, 1.0])


def test_reports_are_strict_json(tmp_path):
    p = tmp_path / "r.json"
    write_json(str(p), {"mean": [np.float32(np.inf), 1.0, float("nan")], "x": {"y": -np.inf}, "n": np.int64(3)})
    text = p.read_text()
    assert "Infinity" not in text and "NaN" not in text
    assert json.loads(text) == {"mean": [None, 1.0, None], "x": {"y": None}, "n": 3}
