"""Bad input, table-driven: every case exits with its status and one line naming the problem,
changes no file that existed before and leaves no file behind (temporary or not).

Each case is (id, argv, expected exit status, message fragment, extra files[, patches]); patches
map a dotted attribute to the value it has during the case (e.g. the available memory). Paths in argv are
relative to a scratch folder that holds ``scene.yaml`` (a small valid scene), ``run.yaml`` (a
run config on it) and the extra files; the command runs with that folder as its working
directory."""

from __future__ import annotations

import hashlib
import os

import pytest

from training.cli import main

SCENE = """\
type: scene
integrator: {type: path, max_depth: 4}
sensor:
  type: perspective
  fov: 40
  to_world: {lookat: {origin: [0, 0, 4], target: [0, 0, 0], up: [0, 1, 0]}}
  sampler: {type: independent, sample_count: 1}
  film: {type: hdrfilm, width: 8, height: 6}
sky: {type: constant, radiance: 1.0}
ball: {type: sphere, radius: 1.0, bsdf: {type: diffuse, reflectance: 0.5}}
"""
RUN = """\
scene: scene.yaml
styles:
  cel: {type: cel, thresholds: [0.5], levels: [0.1, 0.8]}
bindings:
  - {shape: ball, style: cel}
render: {spp: 1, width: 8, height: 6}
"""
RANDOM_BYTES = bytes((i * 7919 + 13) % 256 for i in range(2048))

R = ["render", "scene.yaml"]
T = ["train", "run.yaml", "--out", "trainrun"]
CASES = [
    # files and parsing
    ("missing-config", ["render", "nope.yaml"], 2, "nope.yaml: config not found", {}),
    ("missing-config-name-says-where", ["render", "nope"], 2,
     "nope: config not found (looked for nope and configs/nope.yaml", {}),
    ("yaml-syntax", ["render", "bad.yaml"], 2, "bad.yaml: cannot parse", {"bad.yaml": "a: [1, 2\n"}),
    ("yaml-not-mapping", ["render", "list.yaml"], 2, "list.yaml: top level must be a mapping", {"list.yaml": "- 1\n"}),
    ("yaml-duplicate-key", ["render", "dup.yaml"], 2, "dup.yaml: duplicate key 'ball' on lines 10 and 11",
     {"dup.yaml": SCENE + "ball: {type: cube}\n"}),
    ("yaml-duplicate-flow-key", ["render", "dup2.yaml"], 2, "duplicate key 'radius' on line 10 (twice)",
     {"dup2.yaml": SCENE.replace("radius: 1.0", "radius: 1.0, radius: 2.0")}),
    ("json-duplicate-key", ["render", "dup.json"], 2, "dup.json: duplicate key 'a'",
     {"dup.json": '{"type": "scene", "a": {"type": "sphere"}, "a": {"type": "cube"}}'}),
    ("config-not-utf8", ["render", "bin.yaml"], 2, "bin.yaml: cannot parse", {"bin.yaml": RANDOM_BYTES}),
    # plugins and parameters
    ("unknown-shape-plugin", R + ["--set", "ball.type=blob"], 2, "ball.type: unknown plugin 'blob'", {}),
    ("unknown-plugin-near-a-known-one", R + ["--set", "ball.type=spher"], 2,
     "ball.type: unknown plugin 'spher' (a top-level object is a shape, an emitter, the sensor, the integrator or a "
     "BSDF; did you mean 'sphere'?)", {}),
    ("unknown-sensor-plugin", R + ["--set", "sensor.type=perspectiv"], 2,
     "sensor.type: unknown sensor plugin 'perspectiv' (sensor plugins: perspective, thinlens, orthographic)", {}),
    ("unknown-emitter-plugin", R + ["--set", "sky.type=sunsky"], 2,
     "sky.type: unknown emitter plugin 'sunsky' (emitter plugins: constant, envmap, point, directional, spot, "
     "area on a shape)", {}),
    ("unknown-bsdf-plugin", R + ["--set", "ball.bsdf.type=velvet"], 2, "unknown BSDF plugin 'velvet'", {}),
    ("negative-radius", R + ["--set", "ball.radius=-1"], 2, "ball.radius: must be > 0, got -1", {}),
    ("reflectance-wrong-length", R + ["--set", "ball.bsdf.reflectance=[1,2]"], 2,
     "ball.bsdf.reflectance: expected a float or a list of 3 floats", {}),
    ("reflectance-above-1", R + ["--set", "ball.bsdf.reflectance=1.5"], 2,
     "ball.bsdf.reflectance: must be >= 0.0 and <= 1.0", {}),
    ("radiance-overflows", R + ["--set", "sky.radiance=1e300"], 2, "sky.radiance: must be >= 0.0 and <= 1e+30", {}),
    ("fov-zero", R + ["--set", "sensor.fov=0"], 2, "sensor.fov: must be > 0.0", {}),
    ("fov-180", R + ["--set", "sensor.fov=180"], 2, "sensor.fov: must be > 0.0 and < 180.0", {}),
    ("fov-above-180", R + ["--set", "sensor.fov=270"], 2, "sensor.fov: must be > 0.0 and < 180.0", {}),
    ("max-depth-below-minus-one", R + ["--set", "integrator.max_depth=-5"], 2, "must be >= -1, got -5", {}),
    ("rr-depth-zero", R + ["--set", "integrator.rr_depth=0"], 2, "integrator.rr_depth: must be >= 1, got 0", {}),
    ("set-without-equals", R + ["--set", "sensor.fov"], 2, "--set: expected key=value", {}),
    ("set-unknown-key", R + ["--set", "sensor.nope.x=1"], 2, "no such key 'sensor.nope'", {}),
    ("set-wrong-type", R + ["--set", "ball.bsdf.reflectance=oops"], 2, "expected a float", {}),
    # meshes
    ("mesh-missing", R + ["--set", "ball.type=obj", "--set", "ball.filename=nothere.obj"], 2,
     "ball.filename: mesh file not found", {}),
    ("mesh-random-bytes-obj", R + ["--set", "ball.type=obj", "--set", "ball.filename=rand.obj"], 2,
     "rand.obj: not a text OBJ file (byte", {"rand.obj": RANDOM_BYTES}),
    ("mesh-face-out-of-range", R + ["--set", "ball.type=obj", "--set", "ball.filename=bad.obj"], 2,
     "ball.filename: cannot read mesh file", {"bad.obj": "v 0 0 0\nv 1 0 0\nf 1 2 3\n"}),
    ("mesh-empty-ply", R + ["--set", "ball.type=ply", "--set", "ball.filename=e.ply"], 2,
     "ball.filename: cannot read mesh file", {"e.ply": "\n"}),
    # command-line values
    ("spp-zero", R + ["--spp", "0"], 2, "--spp: must be >= 1, got 0", {}),
    ("width-zero", R + ["--width", "0"], 2, "--width: must be >= 1, got 0", {}),
    ("threads-zero", R + ["--threads", "0"], 2, "--threads: must be >= 1, got 0", {}),
    ("threads-negative", R + ["--threads", "-3"], 2, "--threads: must be >= 1, got -3", {}),
    ("seed-negative", R + ["--seed", "-1"], 2, "--seed: must be >= 0, got -1", {}),
    ("train-resume-without-out", ["train", "run.yaml", "--resume"], 2, "--resume: needs --out RUN_DIR", {}),
    ("run-config-seed-negative", ["render", "run.yaml", "--set", "render.seed=-1"], 2,
     "run.yaml: render.seed: Input should be greater than or equal to 0, got -1", {}),
    ("memory-over-available", R + ["--width", "4096", "--height", "4096"], 2,
     "scene.yaml: a 4096x4096 render needs about 3.6 GiB of memory, 1.0 GiB is available", {},
     {"nlnrc_style.render.available_memory": lambda: 1 << 30}),
    ("memory-over-available-path-tree", ["render", "run.yaml", "--width", "2048", "--height", "1024"], 2,
     "run.yaml: a 2048x1024 render needs about 1.3 GiB of memory, 1.0 GiB is available", {},
     {"nlnrc_style.render.available_memory": lambda: 1 << 30}),
    ("out-under-proc", R + ["--out", "/proc/nlnrc-style/x.exr"], 2,
     "--out: cannot write /proc/nlnrc-style: cannot create files in /proc", {}),
    ("out-folder-is-a-file", R + ["--out", "afile/sub/x.exr"], 2, "--out: cannot write afile/sub: ", {"afile": "keep"}),
    ("train-out-under-a-file", ["train", "run.yaml", "--out", "afile/run"], 2,
     "--out: cannot write afile/run: ", {"afile": "keep"}),
    ("train-out-under-proc", ["train", "run.yaml", "--out", "/proc/nlnrc-style-run"], 2,
     "--out: cannot write /proc/nlnrc-style-run: cannot create files in /proc", {}),
    ("checkpoint-without-cached", R + ["--checkpoint", "x.ckpt"], 2, "--checkpoint goes with --mode cached", {}),
    ("cached-checkpoint-missing", ["render", "run.yaml", "--mode", "cached", "--checkpoint", "none.ckpt"], 2,
     "none.ckpt: checkpoint not found", {}),  # and no empty run folder left behind
    ("cached-without-checkpoint", ["render", "run.yaml", "--mode", "cached"], 2, "needs --checkpoint", {}),
    # run configs
    ("learning-rate-nan", T + ["--set", "cache.optimizer={otype: Adam, learning_rate: .nan}"], 2,
     "run.yaml: cache.optimizer.learning_rate: Input should be a finite number, got nan", {}),
    ("learning-rate-negative-nested", T + ["--set", "cache.optimizer={otype: EMA, decay: 0.9, nested: {otype: "
                                               "ExponentialDecay, nested: {otype: Adam, learning_rate: -0.01}}}"], 2,
     "cache.optimizer.nested.nested.learning_rate: Input should be greater than 0, got -0.01", {}),
    ("ema-decay-one", T + ["--set", "cache.optimizer={otype: EMA, decay: 1.0}"], 2,
     "cache.optimizer.decay: Input should be less than 1", {}),
    ("optimizer-unknown-otype", T + ["--set", "cache.optimizer={otype: SGD}"], 2,
     "cache.optimizer.otype: unknown optimizer otype 'SGD' (allowed: Adam, ExponentialDecay, EMA)", {}),
    ("network-zero-neurons", T + ["--set", "cache.network={otype: FullyFusedMLP, n_neurons: 0}"], 2,
     "cache.network.n_neurons: Input should be greater than or equal to 1, got 0", {}),
    ("network-unknown-key", T + ["--set", "cache.network={otype: FullyFusedMLP, n_neuron: 8}"], 2,
     "cache.network.n_neuron: unknown key 'n_neuron'", {}),
    ("encoding-zero-levels", T + ["--set", "cache.encodings={position: {otype: HashGrid, n_levels: 0}}"], 2,
     "cache.encodings.position.n_levels: Input should be greater than or equal to 1, got 0", {}),
    ("encoding-composite-nested-bad", T + ["--set", "cache.encoding={otype: Composite, nested: [{otype: OneBlob, "
                                               "n_bins: -4, n_dims_to_encode: 3}]}"], 2,
     "cache.encoding.nested[0].n_bins: Input should be greater than or equal to 1, got -4", {}),
    ("loss-unknown-otype", T + ["--set", "cache.loss={otype: L1}"], 2, "cache.loss.otype: Input should be", {}),
    ("training-seed-negative", T + ["--set", "training.seed=-1"], 2,
     "training.seed: Input should be greater than or equal to 0, got -1", {}),
    ("unknown-style", ["render", "run.yaml", "--set", "bindings[0].style=nope"], 2,
     "bindings[0].style: unknown style 'nope'", {}),
    ("unknown-binding-shape", ["render", "run.yaml", "--set", "bindings[0].shape=nope"], 2,
     "unknown shape id 'nope'", {}),
]


def _snapshot(root):
    out = {}
    for dp, dn, fs in os.walk(root):
        dn[:] = [d for d in dn if d != "__pycache__"]
        for d in dn:  # an empty folder left behind counts too
            out[os.path.relpath(os.path.join(dp, d), root) + os.sep] = "folder"
        for f in fs:
            p = os.path.join(dp, f)
            with open(p, "rb") as fh:
                out[os.path.relpath(p, root)] = hashlib.sha256(fh.read()).hexdigest()
    return out


@pytest.mark.parametrize("case", CASES, ids=[c[0] for c in CASES])
def test_bad_input(case, tmp_path, monkeypatch, capsys):
    _, argv, status, fragment, files, *patches = case
    for target, value in (patches[0] if patches else {}).items():
        monkeypatch.setattr(target, value)
    (tmp_path / "scene.yaml").write_text(SCENE)
    (tmp_path / "run.yaml").write_text(RUN)
    for name, content in files.items():
        (tmp_path / name).write_bytes(content if isinstance(content, bytes) else content.encode())
    before = _snapshot(tmp_path)
    monkeypatch.chdir(tmp_path)
    assert main(argv + ["--no-progress"]) == status
    err = capsys.readouterr().err.strip()
    assert fragment in err, err
    assert len(err.splitlines()) == 1 and "Traceback" not in err, err
    assert _snapshot(tmp_path) == before  # nothing changed, nothing left behind
