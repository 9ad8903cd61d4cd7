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
    import dataclasses

    from nlnrc_style.run_config import RunConfig, is_run_config, parse_run_config
    from nlnrc_style.scene_loader import apply_overrides, read_config_file
    from nlnrc_style.styles.binding import StyleSet

    opts = opts or RenderOptions()
    run_over = {}
    from nlnrc_style.render import resolve_config_path

    if not is_run_config(read_config_file(resolve_config_path(config))):
        # A bare scene: a run config without styles (the cache learns plain radiance). Keys of
        # run-config sections go to that run config, the rest to the scene.
        sections = set(RunConfig.model_fields) - {"scene"}
        over = opts.overrides or {}
        run_over = {k: v for k, v in over.items() if k.split(".")[0] in sections}
        opts = dataclasses.replace(opts, overrides={k: v for k, v in over.items() if k not in run_over})
    path, scene, make, resolved, mode, seed = prepare(config, opts)
    if mode != "exact":
        raw = apply_overrides({"scene": resolved["scene"]}, run_over, path, create=True)
        make.cfg = parse_run_config(raw, path)
        make.styleset = StyleSet(scene, {}, [], None)
        resolved = {"run": raw, "scene": resolved["scene"]}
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
