"""A resolved run config: scene, styles, tracer, cached-side settings, hashes."""

from __future__ import annotations

from dataclasses import dataclass

from nlnrc_style.render import RenderOptions, config_hash, prepare
from nlnrc_style.tracing import EmbreeTracer

from .config import CachedSide, parse_cached_side


@dataclass
class Session:
    path: str
    cfg: object  # RunConfig
    side: CachedSide
    scene: object
    styleset: object
    tracer: EmbreeTracer
    resolved: dict
    scene_hash: str
    seed: int


def open_session(config: str, opts: RenderOptions | None = None) -> Session:
    """Resolve a run config (a bare scene is rejected: the cache needs a run config)."""
    opts = opts or RenderOptions()
    # A bare scene is a run config without styles (the cache learns plain radiance): its factory
    # (render._PlainScene) gives that config, with the run-config sections that --set addressed.
    path, scene, make, resolved, mode, seed = prepare(config, opts)
    if mode != "exact":
        resolved = {"run": make.run_dict, "scene": resolved["scene"]}
    cfg = make.cfg
    side = parse_cached_side(cfg, path)
    # The cache learns I(v) under these styles: the hash covers the scene (without the camera and
    # film, which I(v) does not depend on unless a style reads the pixel) and the style settings.
    sd = resolved["scene"]
    if "pixel" not in make.styleset.needs():
        sd = {k: v for k, v in sd.items() if not (isinstance(v, dict) and v.get("type") in ("perspective", "thinlens"))}
    h = config_hash({"scene": sd, "styles": cfg.styles,
                     "bindings": [b.model_dump() for b in cfg.bindings], "global_style": cfg.global_style,
                     "stylize_emitters": cfg.exact.stylize_emitters})
    return Session(path, cfg, side, scene, make.styleset, EmbreeTracer(scene, threads=opts.threads), resolved, h,
                   seed)
