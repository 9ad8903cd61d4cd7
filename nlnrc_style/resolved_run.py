"""One command's run, resolved once: :class:`ResolvedRun` and :func:`resolve_run`.

``render``, ``train`` and ``compare`` each build one :class:`ResolvedRun` from the config name
and the command-line options and pass it down: it holds the config path, the validated run
config, the scene dict as rendered, the loaded :class:`~nlnrc_style.scene.Scene` with its tracer
(one BVH per command), the :class:`~nlnrc_style.styles.binding.StyleSet`, the seed, the mode and
the results of the styles' prepasses (run once, shared by every render of the command).

Its own module so that ``render`` and ``training`` build on it without importing each other,
and so that it imports ``run_config`` without ``run_config`` importing ``render``.
"""

from __future__ import annotations

import dataclasses
import functools
import os
import re
import time
from dataclasses import dataclass, field

from .config_paths import resolve_config_path
from .errors import ConfigError, PrepassError
from .run_config import RunConfig, is_run_config, parse_run_config, resolve_scene_ref
from .scene import Scene
from .scene.loader import apply_overrides, load_scene_dict, read_config_file, sensor_child
from .styles import make_style
from .styles.binding import BindingSpec, StyleSet
from .tracing import EmbreeTracer

#: What a run does: ``plain`` (a bare scene, the plain path tracer), ``exact`` (a run config, the
#: SRE path tree), ``cached`` (``render --mode cached``), ``train``, ``compare``.
#: The style name of the run config's global line dictionary (``lines:``).
LINES = "lines"
MODES = ("plain", "exact", "cached", "train", "compare")


@dataclass
class RenderOptions:
    spp: int | None = None
    seed: int | None = None
    width: int | None = None
    height: int | None = None
    out: str | None = None
    overrides: dict | None = None
    threads: int | None = None
    progress: bool = True
    #: The ``--mode`` asked for (None: what the config implies).
    mode: str | None = None
    #: ``-D name=value`` of a Mitsuba XML scene (its ``$name`` parameters).
    defines: dict | None = None
    #: Read a Mitsuba XML scene permissively (unsupported plugins replaced, with warnings).
    permissive: bool = False
    #: ``--workers N``: render as Ray tasks on a local Ray of N CPUs (None: in this process).
    workers: int | None = None
    #: ``--cluster ADDRESS``: render as Ray tasks on the cluster at ADDRESS.
    cluster: str | None = None

    @property
    def distributed(self) -> bool:
        """True when the work goes to Ray tasks (``--workers``, ``--cluster``)."""
        return self.workers is not None or self.cluster is not None


@dataclass(eq=False)
class ResolvedRun:
    """A config resolved for one command (see the module docstring).

    path : the config file (as resolved from the name given)
    cfg : the validated run config (a bare scene: a run config without styles, with the
        run-config sections ``--set`` gave it, e.g. ``training.*``)
    run_dict : the run config as a dict, after ``--set`` (``render.spp/width/height`` as rendered)
    scene_dict : the scene dict as rendered (after ``--set`` / ``--spp`` / ``--width`` / ``--height``)
    scene : the loaded scene
    styleset : its styles and bindings (none for a bare scene)
    seed : ``--seed``, else the run config's ``render.seed``, else 0
    mode : one of :data:`MODES`
    bare : True when the config is a bare scene, not a run config
    run_overrides : on a bare scene, the ``--set`` keys that address its run config
    threads : tracing threads (``--threads``; None: the tracer's default)
    load_seconds : wall time of resolving in seconds (reading the config, loading the scene)
    prepass_results : ``{prepass key: result}`` once :meth:`run_prepass` has run (None before;
        ``{}`` when no style declares a prepass)
    prepass_seconds : wall time of all prepasses in seconds; None when no style declares one
    """

    path: str
    cfg: RunConfig
    run_dict: dict
    scene_dict: dict
    scene: Scene
    styleset: StyleSet
    seed: int
    mode: str
    bare: bool = False
    run_overrides: dict = field(default_factory=dict)
    threads: int | None = None
    load_seconds: float = 0.0
    prepass_results: dict | None = field(default=None, init=False)
    prepass_seconds: float | None = field(default=None, init=False)

    @functools.cached_property
    def tracer(self) -> EmbreeTracer:
        """The scene's Embree tracer, its BVH built on first use (after the checks that come
        before the work) and shared by every integrator of the run."""
        return EmbreeTracer(self.scene, threads=self.threads)

    @property
    def resolved(self) -> dict:
        """The config as run, for ``config.yaml``, the config hash and checkpoints:
        ``{"run": run_dict, "scene": scene_dict}``; a bare scene rendered (plain or cached)
        without run-config keys is ``{"scene": scene_dict}`` alone."""
        if self.bare and not self.run_overrides and self.mode in ("plain", "cached"):
            return {"scene": self.scene_dict}
        return {"run": self.run_dict, "scene": self.scene_dict}

    def run_prepass(self) -> dict:
        """Run every prepass the styles declare (:meth:`~nlnrc_style.styles.Style.prepass`), once
        per run: later calls return the same results. Each result goes to the styles that share
        its key (through the StyleSet). A prepass that raises fails in one line naming the file
        and the style (:class:`~nlnrc_style.errors.PrepassError`, or its ``ConfigError``)."""
        if self.prepass_results is not None:
            return self.prepass_results
        todo = self.styleset.prepasses()
        results = {}
        t0 = time.perf_counter()
        for key, (pp, idx) in todo.items():
            who = ", ".join(f"styles.{self.styleset.names[k]}" for k in idx)
            try:
                results[key] = pp.run(self.scene, self.tracer, self.seed)
            except ConfigError as e:
                raise ConfigError(e.problem, e.key or who, e.source or self.path) from e
            except Exception as e:  # any failure of the style's code, said in one line
                name = self.styleset.styles[idx[0]].name
                why = " ".join(str(e).split()) or "(no message)"
                raise PrepassError(f"{self.path}: {who}: the prepass of style type {name!r} failed: "
                                   f"{type(e).__name__}: {why}") from e
        self.styleset.bind_prepass(results)
        self.prepass_results = results
        if todo:
            self.prepass_seconds = time.perf_counter() - t0
        return results


# (option, nested object of the sensor, its field): what --spp / --width / --height set.
_SIZE_FIELDS = (("spp", "sampler", "sample_count"), ("width", "film", "width"), ("height", "film", "height"))


def _sensor_of(d: dict):
    return next((v for v in d.values() if isinstance(v, dict) and v.get("type") in ("perspective", "thinlens")),
                None)


def _set_targets(d: dict, keys, sensor) -> dict[str, tuple[str, object]]:
    """Which ``--set`` keys (already applied to the scene dict ``d``) gave the film's width /
    height or the sampler's sample_count: ``{option: (dotted key of the field, value)}``. A key
    may name the field itself or the film / sampler object that holds it."""
    from .scene.loader import FILM_PLUGINS, SAMPLER_PLUGINS

    types = {"film": FILM_PLUGINS, "sampler": SAMPLER_PLUGINS}
    children = {kind: next((v for v in sensor.values() if isinstance(v, dict) and v.get("type") in t), None)
                for kind, t in types.items()}
    found = {}
    for key in keys:
        parts = [p for p in re.split(r"\.|\[(\d+)\]", key) if p]
        chain = [d]
        try:
            for p in parts:
                chain.append(chain[-1][int(p)] if isinstance(chain[-1], list) else chain[-1][p])
        except (KeyError, IndexError, TypeError, ValueError):
            continue
        for opt, kind, fld in _SIZE_FIELDS:
            child = children[kind]
            if child is None:
                continue
            if len(chain) >= 2 and chain[-2] is child and parts[-1] == fld:
                found[opt] = (key, chain[-1])
            elif chain[-1] is child and fld in child:
                found[opt] = (f"{key}.{fld}", child[fld])
    return found


def apply_cli_overrides(d: dict, opts: RenderOptions, source: str, config: dict | None = None,
                        applied=(), prefix: str = "", warnings: list | None = None) -> dict:
    """Apply ``--set`` pairs, then the image size and samples, to a scene dict (in place).

    Precedence, highest first: ``--spp`` / ``--width`` / ``--height``; ``--set`` on the scene;
    ``config`` (a run config's ``render.spp/width/height``: ``{option: (value, from_set)}``,
    ``from_set`` when a ``--set render.*`` gave it); the scene's own values. ``applied`` are
    ``--set`` keys already applied to ``d`` (an inline scene's); ``prefix`` is how the user wrote
    them (``scene.``). Each ``--set`` that loses adds a line to ``warnings``."""
    apply_overrides(d, opts.overrides, source)
    sensor = _sensor_of(d)
    if sensor is None:
        return d
    targets = _set_targets(d, [*(opts.overrides or {}), *applied], sensor)
    for opt, kind, fld in _SIZE_FIELDS:
        flag = getattr(opts, opt)
        cfg_val, cfg_from_set = (config or {}).get(opt, (None, False))
        lost = []  # (the --set that loses, to what)
        if flag is not None:
            value, winner = flag, f"--{opt} {flag}"
            if opt in targets:
                lost.append(f"{prefix}{targets[opt][0]}={targets[opt][1]}")
        elif opt in targets:
            value, winner = None, f"--set {prefix}{targets[opt][0]}={targets[opt][1]}"
        else:
            value, winner = cfg_val, None
        if cfg_from_set and cfg_val is not None and winner is not None:
            lost.append(f"render.{opt}={cfg_val}")
        for what in lost:
            if warnings is not None:
                warnings.append(f"--set {what} is overridden by {winner}")
        if value is not None:
            sensor_child(sensor, kind)[fld] = value
    return d


def run_sections() -> set[str]:
    """Top-level keys of a run config other than ``scene``: on a bare scene, ``--set`` keys that
    start with one of these address its run config (as ``train`` reads them), not the scene."""

    return set(RunConfig.model_fields) - {"scene"}


def _mode(command: str, opts: RenderOptions, bare: bool) -> str:
    if command != "render":
        return command
    if opts.mode == "cached":
        return "cached"
    return "plain" if bare else "exact"


def resolve_run(config: str, opts: RenderOptions, command: str = "render") -> ResolvedRun:
    """Resolve ``config`` (a name or path) for ``command`` (``render``, ``train`` or ``compare``).

    A run config (top-level ``scene``) renders with the SRE path tree; a bare scene with the
    plain path tracer, and is a run config without styles for ``train`` / ``--mode cached``.
    ``--set`` keys address the run config; ``scene.*`` keys reach into a scene referenced by
    path; on a bare scene, keys of the run-config sections (``training.*``, ...) address its run
    config, which a plain render refuses. The tracer is built on first use (:attr:`ResolvedRun.tracer`)."""
    t0 = time.perf_counter()
    path = resolve_config_path(config)
    raw = read_config_file(path, opts.defines, opts.permissive)
    warnings: list[str] = []  # --set values that lose to a higher precedence (see apply_cli_overrides)
    if not is_run_config(raw):
        sections = run_sections()
        over = opts.overrides or {}
        run_over = {k: v for k, v in over.items() if re.split(r"[.\[]", k)[0] in sections}
        sopts = dataclasses.replace(opts, overrides={k: v for k, v in over.items() if k not in run_over})
        d = apply_cli_overrides(raw, sopts, path, warnings=warnings)
        scene = load_scene_dict(d, source=path, base_dir=os.path.dirname(os.path.abspath(path)))
        scene.warnings[:0] = warnings
        mode = _mode(command, opts, bare=True)
        if opts.mode == "exact":
            scene.warnings.append("--mode exact on a scene without styles: rendered with the plain path tracer "
                                  "(the same image: nothing is styled)")
        if mode == "plain" and run_over:
            raise ConfigError("a run-config setting: a plain render of a scene does not read it (it goes with train "
                              "and --mode cached, or in a run config)", next(iter(run_over)), "--set")
        run_dict = apply_overrides({"scene": d}, run_over, path, create=True)
        return ResolvedRun(path, parse_run_config(run_dict, path), run_dict, d, scene, StyleSet(scene, {}, [], None),
                           opts.seed or 0, mode, bare=True, run_overrides=run_over, threads=opts.threads,
                           load_seconds=time.perf_counter() - t0)
    run_over, scene_over = {}, {}
    for k, v in (opts.overrides or {}).items():
        (scene_over if k.startswith("scene.") and not isinstance(raw.get("scene"), dict) else run_over)[k] = v
    apply_overrides(raw, run_over, path, create=True)
    cfg = parse_run_config(raw, path)
    sd, scene_src, base_dir = resolve_scene_ref(cfg, path, opts.defines, opts.permissive)
    r = cfg.render
    # render.spp/width/height are config values: --set on the scene beats them, flags beat both.
    sopts = RenderOptions(spp=opts.spp, width=opts.width, height=opts.height,
                          overrides={k[len("scene."):]: v for k, v in scene_over.items()})
    inline = [k[len("scene."):] for k in run_over if k.startswith("scene.")]
    sd = apply_cli_overrides(sd, sopts, scene_src, applied=inline, prefix="scene.", warnings=warnings,
                             config={o: (getattr(r, o), f"render.{o}" in run_over) for o in ("spp", "width", "height")})
    scene = load_scene_dict(sd, source=scene_src, base_dir=base_dir)
    scene.warnings[:0] = warnings
    if isinstance(raw.get("render"), dict):  # the resolved config renders as this run did
        for o in ("spp", "width", "height"):
            if raw["render"].get(o) is not None:
                raw["render"][o] = getattr(scene, o)
    try:
        styles = {name: make_style(sdict, f"styles.{name}", name) for name, sdict in cfg.styles.items()}
        tests = []
        if cfg.lines is not None:
            if LINES in styles:
                raise ConfigError(f"the style name {LINES!r} is the line dictionary's (the 'lines' section); "
                                  "rename the style", f"styles.{LINES}")
            styles[LINES] = make_style({"type": "feature_lines", **cfg.lines}, "lines", LINES)
            tests.append(LINES)
        styleset = StyleSet(scene, styles, [BindingSpec(**b.model_dump()) for b in cfg.bindings],
                            cfg.global_style, cfg.exact.stylize_emitters, source=path, tests=tests, tone=cfg.tone)
    except ConfigError as e:
        raise e.with_source(path) from None
    seed = opts.seed if opts.seed is not None else r.seed
    return ResolvedRun(path, cfg, raw, sd, scene, styleset, seed, _mode(command, opts, bare=False),
                       threads=opts.threads, load_seconds=time.perf_counter() - t0)

