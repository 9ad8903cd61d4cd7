"""``render --mode cached``: the CachedIntegrator with a cache loaded from a checkpoint."""

from __future__ import annotations

from cache.features import FeatureSpec
from cache.model import load_checkpoint
from nlnrc_style.integrators import CachedIntegrator

from .session import Session


def cached_integrator(session: Session, cache) -> CachedIntegrator:
    """The cached render of ``session``'s run with ``cache`` and the run's ``cached`` settings."""
    run, c = session.run, session.side.cached
    return CachedIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact, cache, c.gather,
                            gather_glossy=c.gather_glossy, direct_samples=c.direct_samples)


class CachedFactory:
    """The cached render of a run from a checkpoint's bytes: ``factory(run)`` is the
    CachedIntegrator on ``run`` (a Ray task's copy of the run), with the cached-side settings
    ``side`` and the scene hash the checkpoint must match. Picklable, so render tasks make their
    own (:mod:`nlnrc_style.cluster`); the checkpoint travels with it, not as a file."""

    def __init__(self, side, scene_hash: str, checkpoint: str):
        self.side, self.scene_hash, self.name = side, scene_hash, checkpoint
        with open(checkpoint, "rb") as f:
            self.data = f.read()

    def __call__(self, run) -> CachedIntegrator:
        import tempfile

        spec = FeatureSpec.for_scene(run.scene, run.styleset)
        with tempfile.NamedTemporaryFile(suffix=".ckpt") as f:
            f.write(self.data)
            f.flush()
            cache, _ = load_checkpoint(f.name, spec, self.scene_hash, bfloat16=self.side.cached.bfloat16)
        return cached_integrator(Session(run, self.side, self.scene_hash), cache)


def cached_hook(session: Session, checkpoint: str):
    """An integrator hook for :func:`nlnrc_style.render.render_config` of ``session.run``: the
    cached render on the run's scene, tracer and styles (one scene, one BVH for both sides).
    Its ``factory()`` gives a :class:`CachedFactory` for renders on Ray."""

    def hook(run):
        if run is not session.run:
            raise ValueError("cached_hook: render_config was given another run than the session's")
        side = session.side
        spec = FeatureSpec.for_scene(run.scene, run.styleset)
        cache, _ = load_checkpoint(checkpoint, spec, session.scene_hash, bfloat16=side.cached.bfloat16)
        it = cached_integrator(session, cache)
        return it, {"cached": {"checkpoint": checkpoint, "step": cache.step, "gather": side.cached.gather,
                               "gather_glossy": side.cached.gather_glossy,
                               "split_direct": cache.split_direct, "direct_samples": side.cached.direct_samples,
                               "feature_spec": spec.fields, "bfloat16": cache.bfloat16}}

    hook.factory = lambda: CachedFactory(session.side, session.scene_hash, checkpoint)
    return hook
