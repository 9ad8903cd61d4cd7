"""``render --mode cached``: the CachedIntegrator with a cache loaded from a checkpoint."""

from __future__ import annotations

from cache.features import FeatureSpec
from cache.model import load_checkpoint
from nlnrc_style.integrators import CachedIntegrator

from .config import parse_cached_side
from .session import open_session


def cached_hook(config: str, opts, checkpoint: str):
    """An integrator hook for :func:`nlnrc_style.render.render_config`."""
    s = open_session(config, opts)

    def hook(scene, tracer, make, mode):
        side = parse_cached_side(make.cfg, s.path)
        spec = FeatureSpec.for_scene(scene, make.styleset)
        cache, st = load_checkpoint(checkpoint, spec, s.scene_hash, bfloat16=side.cached.bfloat16)
        it = CachedIntegrator(scene, tracer, make.styleset, make.cfg.exact, cache, side.cached.gather)
        return it, "cached", {"cached": {"checkpoint": checkpoint, "step": cache.step, "gather": side.cached.gather,
                                         "feature_spec": spec.fields, "bfloat16": cache.bfloat16}}

    return hook
