"""Renders saved before the path-engine refactor (issue 11), to check that images stay
bit-identical for the same seed wherever the estimator did not change.

Every route of every integrator is covered: the plain tracer's streamed parts, the path tree's
streamed (plain) children and its general route, delta chains and gathers of the cached render
(with a deterministic stand-in for the network, so torch is not needed) and training paths with
their bootstrapped targets.

    python tests/golden.py --write      # record tests/data/golden.npz (only before a refactor)
"""

from __future__ import annotations

import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
ROOT = os.path.dirname(HERE)
DATA = os.path.join(HERE, "data", "golden.npz")
SIZE = {"width": 20, "height": 16}
SPP = 4
SEED = 7

# A glass ball with a style of its own (a styled smooth vertex: delta chains in the cached
# render, the general route in the path tree) in the glass scene.
GLASS_STYLED = {
    "scene": os.path.join(ROOT, "configs", "glass.yaml"),
    "styles": {"cel": {"type": "cel", "thresholds": [0.15, 0.5], "levels": [0.05, 0.3, 0.8]}},
    "bindings": [{"shape": "glass-ball", "style": "cel"}, {"bsdf": "grey", "style": "cel", "then": "disable"}],
    "exact": {"inner_samples": [4, 2, 1]},
}


class FakeCache:
    """A deterministic radiance cache: a smooth function of the record (no torch)."""

    def query(self, rec):
        x = 0.3 + 0.2 * np.abs(rec.normal) + 0.1 * np.sin(3.0 * rec.p)
        return x * (1.0 + 0.1 * rec.depth[:, None]) + 0.5 * rec.emission


def _prepare(config, overrides=None):
    """The resolved run of ``config``, its film filter set to the pixel box: the renders were
    saved before the gaussian filter became the default."""
    from nlnrc_style.scene.rfilter import ReconstructionFilter

    run = _resolve(config, overrides)
    run.scene.camera.rfilter = ReconstructionFilter("box", 0.5, 0.0)
    return run


def _resolve(config, overrides=None):
    from nlnrc_style.render import RenderOptions, resolve_run

    opts = RenderOptions(spp=SPP, seed=SEED, overrides=dict(overrides or {}), **SIZE)
    if isinstance(config, dict):
        import tempfile

        import yaml

        fd, path = tempfile.mkstemp(suffix=".yaml", dir=HERE)
        with os.fdopen(fd, "w") as f:
            yaml.safe_dump(config, f)
        try:
            return resolve_run(path, opts)
        finally:
            os.unlink(path)
    return resolve_run(config, opts)


def _film(integ, spp=SPP, seed=SEED) -> dict[str, np.ndarray]:
    film = integ.render(spp, seed)
    out = {"rgb": film.rgb, "albedo": film.albedo, "normal": film.normal, "depth": film.depth,
           "shape_id": film.shape_id}
    # The inner_I channels (the compare diagnosis) came after these renders were saved; they are
    # tested in tests/test_inner_aovs.py.
    out.update({f"extra_{k}": v for k, v in film.extra.items() if not k.startswith("inner_I_")})
    return out


def _cfg(name):
    return os.path.join(ROOT, "configs", name)


def plain(config):
    from nlnrc_style.render import integrator_of

    return _film(integrator_of(_prepare(config)))


def exact(config, overrides=None, fuse=True):
    from nlnrc_style.render import integrator_of

    integ = integrator_of(_prepare(config, overrides))
    integ.fuse_plain_children = fuse
    return _film(integ)


def cached(config, gather, overrides=None):
    from nlnrc_style.integrators import CachedIntegrator

    run = _prepare(config, overrides)
    integ = CachedIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact, FakeCache(), gather=gather)
    return _film(integ)


def training(config, td_lambda=0.0):
    from nlnrc_style.integrators import NRCSampler

    run = _prepare(config)
    s = NRCSampler(run.scene, run.tracer, run.styleset, run.cfg.exact)
    tp = s.training_paths(512, SEED, 3)
    pred = FakeCache().query(tp.records)
    T = s.targets(tp, pred, td_lambda)
    r = tp.records
    return {"targets": T, "p": r.p, "normal": r.normal, "depth": r.depth, "style": tp.style, "nxt": tp.nxt,
            "direct": tp.direct, "escaped": tp.escaped, "beta_next": tp.beta_next}


def cases():
    """name -> zero-argument function returning a dict of arrays."""
    c = {}
    for name in ("cornell-box", "glass.yaml", "dof.yaml", "environment.yaml", "glossy.yaml"):
        c[f"plain/{name}"] = lambda n=name: plain(n if n == "cornell-box" else _cfg(n))
    for name in ("cel-cornell.yaml", "halftone.yaml", "hatching.yaml", "ramp-glossy.yaml"):
        c[f"exact/{name}"] = lambda n=name: exact(_cfg(n))
    c["exact/cel-compare.yaml"] = lambda: exact(_cfg("cel-compare.yaml"), {"exact.inner_samples": [4]})
    c["exact/ramp-glossy.yaml/general"] = lambda: exact(_cfg("ramp-glossy.yaml"), fuse=False)
    c["exact/glass-styled"] = lambda: exact(GLASS_STYLED)
    c["exact/glass-styled/general"] = lambda: exact(GLASS_STYLED, fuse=False)
    gamma = {**GLASS_STYLED, "styles": {"cel": {"type": "gamma", "gamma": 2.2}}}
    c["exact/glass-gamma/chebyshev"] = lambda: exact(
        gamma, {"exact.estimator": "chebyshev", "exact.chebyshev.degree": 3, "exact.inner_samples": [3, 1]})
    c["exact/glass-gamma/power_series"] = lambda: exact(
        gamma, {"exact.estimator": "power_series", "exact.inner_samples": [3, 1]})
    c["cached/cel-compare.yaml/gather0"] = lambda: cached(_cfg("cel-compare.yaml"), 0)
    c["cached/cel-compare.yaml/gather4"] = lambda: cached(_cfg("cel-compare.yaml"), 4)
    c["cached/ramp-glossy.yaml/gather2"] = lambda: cached(_cfg("ramp-glossy.yaml"), 2)
    c["cached/glass-styled/gather3"] = lambda: cached(GLASS_STYLED, 3)
    c["cached/glass-styled/gather0"] = lambda: cached(GLASS_STYLED, 0)
    c["train/cel-cornell.yaml"] = lambda: training(_cfg("cel-cornell.yaml"))
    c["train/glass-styled"] = lambda: training(GLASS_STYLED)
    c["train/glass-styled/lambda"] = lambda: training(GLASS_STYLED, 0.5)
    return c


def write():
    out = {}
    for name, fn in cases().items():
        for k, v in fn().items():
            out[f"{name}::{k}"] = np.asarray(v)
        print(name, "ok", flush=True)
    os.makedirs(os.path.dirname(DATA), exist_ok=True)
    np.savez_compressed(DATA, **out)
    print("wrote", DATA, len(out), "arrays")


if __name__ == "__main__":
    if "--write" in sys.argv:
        write()
    else:
        print(__doc__)
