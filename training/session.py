"""The cached side of a resolved run: its typed settings and the hash checkpoints are checked against."""

from __future__ import annotations

from dataclasses import dataclass, field

from nlnrc_style.render import config_hash
from nlnrc_style.resolved_run import RenderOptions, ResolvedRun, resolve_run

from .config import CachedSide, parse_cached_side


def _of_run(name: str) -> property:
    """A read-only attribute of the session that is the run's attribute ``name``."""
    return property(lambda self: getattr(self.run, name), doc=f"``run.{name}``")


@dataclass(eq=False)
class Session:
    """A :class:`~nlnrc_style.resolved_run.ResolvedRun` with the cached-side settings ``side`` and
    ``scene_hash`` (what a checkpoint must match); the run's scene, tracer (one BVH), styles
    (with their prepass results) and seed are those of ``run``."""

    run: ResolvedRun
    side: CachedSide
    scene_hash: str
    #: What the cache models and why (:func:`~.plan.resolve_plan`, which resolved ``side``'s
    #: ``auto`` settings).
    plan: list = field(default_factory=list)

    # What the trainer, the comparison and the cached render read from the run, passed on.
    path = _of_run("path")
    cfg = _of_run("cfg")
    scene = _of_run("scene")
    styleset = _of_run("styleset")
    tracer = _of_run("tracer")
    resolved = _of_run("resolved")
    seed = _of_run("seed")


def open_session(config: str | ResolvedRun, opts: RenderOptions | None = None, mode: str = "train") -> Session:
    """The cached side of ``config``: a run resolved already (``render --mode cached`` resolves
    it once for both sides), or a config name resolved here for ``mode`` (``train`` or
    ``compare``). A bare scene is a run config without styles (the cache learns plain radiance),
    with the run-config sections that ``--set`` addressed."""
    run = config if isinstance(config, ResolvedRun) else resolve_run(config, opts or RenderOptions(), mode)
    side = parse_cached_side(run.cfg, run.path)
    cfg = run.cfg
    # The cache learns I(v) under these styles: the hash covers the scene (without the camera and
    # film, which I(v) does not depend on unless a style reads the pixel) and the style settings.
    sd = run.scene_dict
    if "pixel" not in run.styleset.needs():
        sd = {k: v for k, v in sd.items() if not (isinstance(v, dict) and v.get("type") in ("perspective", "thinlens"))}
    h = config_hash({"scene": sd, "styles": cfg.styles,
                     "bindings": [b.model_dump() for b in cfg.bindings], "global_style": cfg.global_style,
                     "stylize_emitters": cfg.exact.stylize_emitters})
    from .plan import resolve_plan

    return Session(run, side, h, resolve_plan(run, side))
