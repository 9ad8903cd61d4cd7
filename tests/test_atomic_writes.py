"""Atomic writes: a write that fails half-way leaves the previous file readable and no stray
temporary file; the temporary file is created beside the target (same directory, so the final
rename is atomic). Outputs (EXR, PNG, JSON, text) and cache checkpoints."""

import json
import os

import numpy as np
import pytest
import torch

from nlnrc_style import outputs
from nlnrc_style.outputs import atomic_path, write_exr, write_json, write_png, write_text


def test_atomic_path_failing_half_way(tmp_path):
    target = tmp_path / "sub" / "a.txt"
    write_text(str(target), "old")
    seen = []
    with pytest.raises(OSError, match="disk full"), atomic_path(str(target)) as tmp:
        seen.append(tmp)
        with open(tmp, "w") as f:
            f.write("new, half")
        raise OSError("disk full")
    assert os.path.dirname(seen[0]) == str(target.parent)  # beside the target
    assert target.read_text() == "old"
    assert os.listdir(target.parent) == ["a.txt"]


def test_json_and_png_writes_failing_half_way(tmp_path, monkeypatch):
    from PIL import Image

    j, p = tmp_path / "r.json", tmp_path / "r.png"
    write_json(str(j), {"a": 1})
    write_png(str(p), np.full((2, 2, 3), 0.5, np.float32))
    png = p.read_bytes()
    dirs = []

    def half_dump(obj, f, **kw):
        dirs.append(os.path.dirname(f.name))
        f.write('{"a": ')
        f.flush()
        raise OSError("disk full")

    def half_save(self, fp, format=None, **kw):
        dirs.append(os.path.dirname(fp))
        with open(fp, "wb") as f:
            f.write(png[:10])
        raise OSError("disk full")

    monkeypatch.setattr(json, "dump", half_dump)
    monkeypatch.setattr(Image.Image, "save", half_save)
    with pytest.raises(OSError):
        write_json(str(j), {"a": 2})
    with pytest.raises(OSError):
        write_png(str(p), np.zeros((2, 2, 3), np.float32))
    monkeypatch.undo()
    assert dirs == [str(tmp_path)] * 2
    assert json.loads(j.read_text()) == {"a": 1} and p.read_bytes() == png
    assert sorted(os.listdir(tmp_path)) == ["r.json", "r.png"]


def test_every_writer_goes_through_atomic_path(tmp_path, monkeypatch):
    targets = []
    real = outputs.atomic_path

    def recording(path):
        targets.append(path)
        return real(path)

    monkeypatch.setattr(outputs, "atomic_path", recording)
    img = {"rgb": np.zeros((2, 2, 3)), "albedo": np.zeros((2, 2, 3)), "normal": np.zeros((2, 2, 3)),
           "depth": np.zeros((2, 2)), "shape_id": np.zeros((2, 2), np.int64)}
    names = ["a.exr", "a.png", "a.json", "a.txt"]
    write_exr(str(tmp_path / names[0]), img)
    write_png(str(tmp_path / names[1]), img["rgb"])
    write_json(str(tmp_path / names[2]), {})
    write_text(str(tmp_path / names[3]), "")
    assert targets == [str(tmp_path / n) for n in names]
    assert sorted(os.listdir(tmp_path)) == sorted(names)


def _cache():
    from cache.features import FeatureSpec
    from cache.model import NeuralRadianceCache
    from nlnrc_style.resolved_run import RenderOptions, resolve_run

    run = resolve_run("cornell-box", RenderOptions(width=4, height=4), "train")
    return NeuralRadianceCache(FeatureSpec.for_scene(run.scene, run.styleset),
                               network={"otype": "FullyFusedMLP", "n_neurons": 8, "n_hidden_layers": 1})


def test_checkpoint_write_failing_half_way_keeps_the_previous(tmp_path, monkeypatch):
    from cache.model import load_checkpoint, save_checkpoint

    cache = _cache()
    ck = tmp_path / "checkpoints" / "step-000000001.ckpt"
    save_checkpoint(str(ck), cache, "hash-1", {"run": 1})
    good = ck.read_bytes()
    dirs = []

    def half_save(obj, f, *a, **kw):
        dirs.append(os.path.dirname(os.path.abspath(f)))
        with open(f, "wb") as fh:
            fh.write(good[: len(good) // 2])
        raise OSError("disk full")

    monkeypatch.setattr(torch, "save", half_save)
    for target in (ck, ck.parent / "step-000000002.ckpt"):  # overwriting, and a new checkpoint
        with pytest.raises(OSError, match="disk full"):
            save_checkpoint(str(target), cache, "hash-1", {"run": 2})
    monkeypatch.undo()
    assert dirs == [str(ck.parent)] * 2  # the temporary file was beside the target
    assert os.listdir(ck.parent) == [ck.name]  # nothing half-written, no temporary left
    _, st = load_checkpoint(str(ck), scene_hash="hash-1")
    assert st["config"] == {"run": 1}
