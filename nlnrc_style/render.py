"""Render jobs: resolve a config, render it, write EXR + PNG + report.json (+ resolved config)."""

from __future__ import annotations

import contextlib
import hashlib
import json
import os
import threading
import time

import yaml

from . import __version__
from .config_paths import BUILTIN_DIR, builtin_configs, resolve_config_path  # noqa: F401  (re-exported)
from .errors import ConfigError
from .integrators import PathTracer, PathTreeIntegrator, RenderStats
from .outputs import (
    OutputError,
    all_or_nothing,
    check_writable,
    new_run_dir,
    progress_bar,
    rescue_dir,
    write_exr,
    write_json,
    write_png,
    write_text,
)
from .resolved_run import (  # noqa: F401  (RenderOptions, apply_cli_overrides, run_sections re-exported)
    RenderOptions,
    ResolvedRun,
    apply_cli_overrides,
    resolve_run,
    run_sections,
)


def config_hash(d: dict) -> str:
    """Stable short hash of a config dict."""
    return hashlib.sha256(json.dumps(d, sort_keys=True, default=str).encode()).hexdigest()[:16]


def default_out(config_path: str) -> str:
    """``runs/<config>/<timestamp>/render.exr`` in a run folder created for this render alone
    (see :func:`~nlnrc_style.outputs.new_run_dir`)."""
    stem = os.path.splitext(os.path.basename(config_path))[0]
    return os.path.join(new_run_dir(os.path.join("runs", stem)), "render.exr")


#: Seconds of kernel warm-up after which the compile notice is shown even with a kernel cache
#: (a kernel that is not in it yet compiles: the first render of another kind, e.g. the path tree).
COMPILE_NOTICE_AFTER = 3.0
COMPILE_NOTICE = "compiling kernels (first run only; up to a minute)"


def kernel_cache_is_cold() -> bool:
    """True when the numba cache folder of these sources holds no compiled kernels yet."""
    d = os.environ.get("NUMBA_CACHE_DIR", "")
    for _, _, files in os.walk(d):
        if any(f.endswith(".nbi") for f in files):
            return False
    return True


@contextlib.contextmanager
def compile_notice(log, after: float | None = None):
    """Say ``compiling kernels`` while kernels compile: at once when the kernel cache is empty,
    else when the block takes longer than ``after`` seconds (kernels missing from the cache)."""
    if kernel_cache_is_cold():
        log(COMPILE_NOTICE)
        yield
        return
    timer = threading.Timer(COMPILE_NOTICE_AFTER if after is None else after, log, (COMPILE_NOTICE,))
    timer.daemon = True
    timer.start()
    try:
        yield
    finally:
        timer.cancel()


# Peak memory of a render, measured (peak RSS less the process before the render; cornell-box,
# 2048^2 at 1 spp: 217 B per pixel for the film's float64 sums and the float32 images, EXR and PNG
# written from them; the path tree at 1024^2: about 3 kB per sample of its wavefront).
FILM_BYTES_PER_PIXEL = 220
EXTRA_BYTES_PER_PIXEL = 24  # each extra AOV of the path tree (float64 sum, float32 image, EXR copy)
PLAIN_BYTES_PER_SAMPLE = 600
WAVEFRONT_BYTES_PER_SAMPLE = 3000


def available_memory() -> int | None:
    """Bytes of memory available to a new allocation (MemAvailable of /proc/meminfo, else the
    free physical pages); None when the system does not say."""
    try:
        with open("/proc/meminfo") as f:
            for line in f:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE")
    except (ValueError, OSError, AttributeError):
        return None


def estimate_memory(width: int, height: int, spp: int, mode: str, threads: int | None = None) -> int:
    """Estimated peak bytes a render adds: the film's per-pixel arrays and the images written from
    them, plus the sample buffers in flight (the plain tracer's window of parts, or one wavefront
    batch of the path tree / cached render)."""
    from .integrators import base as pw

    px = width * height
    total = px * spp
    if mode == "plain":
        workers = threads or min(2, os.cpu_count() or 1)
        batch, per = min(total, 4 * max(workers, 1) * pw.PART + pw.PART), PLAIN_BYTES_PER_SAMPLE
        extras = 0
    else:
        batch, per = min(total, pw.DEFAULT_BATCH), WAVEFRONT_BYTES_PER_SAMPLE
        extras = 3
    return px * (FILM_BYTES_PER_PIXEL + extras * EXTRA_BYTES_PER_PIXEL) + batch * per


def check_memory(width: int, height: int, spp: int, mode: str, threads: int | None, source: str) -> None:
    """Refuse, in one line, a render whose estimated peak memory exceeds what is available."""
    need = estimate_memory(width, height, spp, mode, threads)
    have = available_memory()
    if have is not None and need > have:
        raise ConfigError(f"a {width}x{height} render needs about {need / 2**30:.1f} GiB of memory, "
                          f"{have / 2**30:.1f} GiB is available (lower --width/--height)", source=source)


def _duration(s: float) -> str:
    if s < 120:
        return f"{s:.0f} s"
    if s < 7200:
        return f"{s / 60:.0f} min"
    if s < 2 * 86400:
        return f"{s / 3600:.1f} h"
    if s < 2 * 365 * 86400:
        return f"{s / 86400:.1f} days"
    return f"{s / (365 * 86400):.3g} years"


#: The expected time is said after the first part when the rest would take longer than this.
EXPECTED_TIME_AFTER = 10.0
#: Seconds after the first part over which the rate is measured.
EXPECTED_TIME_WINDOW = 1.0


class _Expected:
    """A progress callback that says, once, how long the whole render should take (when that is
    more than EXPECTED_TIME_AFTER), then passes on to ``inner``. The rate is measured from the end
    of the first part (which also pays for starting the workers) over at least ``window`` seconds,
    so the line comes about a second after the first part."""

    def __init__(self, total: int, log, inner=None, window: float | None = None):
        self.total, self.log, self.inner = total, log, inner
        self.window = EXPECTED_TIME_WINDOW if window is None else window
        self.done, self.said, self.first = 0, False, None

    def __call__(self, n: int) -> None:
        self.done += n
        now = time.perf_counter()
        if self.first is None:
            self.first = (now, self.done)
        elif not self.said and now - self.first[0] >= self.window:
            self.said = True
            rate = (self.done - self.first[1]) / (now - self.first[0])
            rest = (self.total - self.done) / rate if rate > 0 else float("inf")
            if rest > EXPECTED_TIME_AFTER:
                self._say(f"expected time: about {_duration(rest)} more for {self.total:,} samples "
                         f"({rate:,.0f} samples/s; Ctrl-C keeps the image so far)")
        if self.inner is not None:
            self.inner(n)

    def _say(self, msg: str) -> None:
        bar = getattr(self.inner, "__self__", None)  # a tqdm bar on a terminal: clear it, print, redraw
        if hasattr(bar, "clear") and hasattr(bar, "refresh"):
            bar.clear()
            self.log(msg)
            bar.refresh()
        else:
            self.log(msg)


def integrator_of(run: ResolvedRun):
    """The integrator of a ``plain`` or ``exact`` run: the plain path tracer or the SRE path tree
    (with the run's tracer and styles)."""
    if run.mode == "plain":
        if run.styleset.tests:
            # Feature lines (vertex tests) are linear blends: the plain render runs them on the
            # path tree's general route with no material style, so nothing branches.
            return PathTreeIntegrator(run.scene, run.tracer, run.styleset.tests_only(), run.cfg.exact)
        return PathTracer(run.scene, run.tracer)
    try:
        return PathTreeIntegrator(run.scene, run.tracer, run.styleset, run.cfg.exact)
    except ConfigError as e:
        raise e.with_source(run.path) from None


def _render_on_ray(run: ResolvedRun, opts: RenderOptions, integrator_hook, stats: RenderStats, log=print):
    """The render of :func:`render_config` as Ray tasks (:mod:`nlnrc_style.cluster`): returns
    (film, the driver's integrator, warm-up seconds (0: the workers warm up in their tasks), wall
    seconds of the tasks, the report's extra entries). ``stats`` gets the tasks' merged stats
    (their stage seconds summed over the tasks). Ctrl-C cancels the tasks and writes nothing."""
    from . import cluster

    factory, extra, mine = integrator_of, {}, None
    if integrator_hook is not None:
        if not hasattr(integrator_hook, "factory"):
            raise ConfigError("this integrator does not run on Ray (drop --workers/--cluster)",
                              "--workers" if opts.workers is not None else "--cluster")
        mine, extra = integrator_hook(run)  # its checks (a checkpoint that does not fit) before any task
        factory = integrator_hook.factory()
    bar = None
    if opts.progress:
        def bar(total):
            return progress_bar(total=total, desc=f"render {os.path.basename(run.path)}", unit="task")
    t0 = time.perf_counter()
    res = cluster.render_distributed(run, factory, opts.workers, opts.cluster, progress=bar, log=log, integrator=mine)
    wall = time.perf_counter() - t0 - res.start_seconds  # the render, without starting Ray
    stats.rays.update(res.stats.rays)
    stats.vertices, stats.nan_caught, stats.samples = res.stats.vertices, res.stats.nan_caught, res.stats.samples
    stats.timings.update(res.stats.timings)
    report = {**extra, "cluster": {
        "workers": res.workers, "address": res.address, "ray_start_s": res.start_seconds, "tasks": res.tasks,
        "task_seconds_total": sum(t["seconds"] for t in res.tasks),
        "note": "stage seconds (timings_s) are summed over the tasks; render is the wall time once Ray was up"}}
    return res.film, res.integrator, 0.0, wall, report


def resolve_render(config: str, opts: RenderOptions) -> ResolvedRun:
    """Check the render flags (``--spp``, ``--width``, ``--height``, ``--threads``, ``--seed``,
    ``--out``), then resolve ``config`` for a render (:func:`~nlnrc_style.resolved_run.resolve_run`)."""
    if opts.spp is not None and opts.spp < 1:
        raise ConfigError(f"must be >= 1, got {opts.spp}", "--spp")
    for k in ("width", "height"):
        v = getattr(opts, k)
        if v is not None and v < 1:
            raise ConfigError(f"must be >= 1, got {v}", f"--{k}")
    if opts.threads is not None and opts.threads < 1:
        raise ConfigError(f"must be >= 1, got {opts.threads}", "--threads")
    if opts.seed is not None and opts.seed < 0:
        raise ConfigError(f"must be >= 0, got {opts.seed}", "--seed")
    if opts.distributed:
        from .cluster import check_ray_options

        check_ray_options(opts.workers)
    if opts.out is not None and not opts.out.endswith(".exr"):
        raise ConfigError(f"output must end in .exr, got {opts.out!r}", "--out")
    return resolve_run(config, opts, "render")


def render_config(run: str | ResolvedRun, opts: RenderOptions, log=print, integrator_hook=None) -> dict:
    """Render a scene or run config end to end. Returns the report dict (also written to disk).

    ``run`` is a config name or path (resolved here, :func:`resolve_render`) or a run resolved
    already (the command line's, shared with the cached side). ``integrator_hook(run) ->
    (integrator, extra_report)`` lets a caller substitute the integrator (the cached render of
    ``training``); else :func:`integrator_of`. The styles' prepasses run once, after the
    integrator is made and before its kernels warm up (``timings_s.prepass`` in the report when
    there is one)."""
    if not isinstance(run, ResolvedRun):
        run = resolve_render(run, opts)
    t_load = time.perf_counter()
    path, scene, mode, seed = run.path, run.scene, run.mode, run.seed
    check_memory(scene.width, scene.height, scene.spp, mode, opts.threads, path)
    # The destination, before the work (no folder is made yet): a file where a folder is expected,
    # a read-only or missing file system fail here rather than after the render.
    if opts.out is not None:
        check_writable(os.path.dirname(opts.out) or ".", "--out")
    else:
        check_writable(os.path.join("runs", os.path.splitext(os.path.basename(path))[0]), None)
    run.tracer  # noqa: B018 - the BVH, built now (after the checks), timed as loading
    t_load = run.load_seconds + time.perf_counter() - t_load
    d = run.resolved
    spp = scene.spp
    total = scene.width * scene.height * spp
    for w in scene.warnings:
        log(f"warning: {w}")
    stats = RenderStats()
    if opts.distributed:
        film, pt, t_warm, wall, extra_report = _render_on_ray(run, opts, integrator_hook, stats, log)
    else:
        pt, extra_report = integrator_hook(run) if integrator_hook is not None else (integrator_of(run), {})
        run.run_prepass()  # before the warm-up, which evaluates styles
        with compile_notice(log):  # before the bar: the bar would sit at 0 % while kernels compile
            t_warm = pt.warm_up()
        bar = None
        if opts.progress:  # a bar on a terminal, a few plain lines in a log
            bar = progress_bar(total=total, desc=f"render {os.path.basename(path)}", unit="spl", unit_scale=True)
        t0 = time.perf_counter()
        try:
            film = pt.render(spp, seed, progress=_Expected(total, log, bar.update if bar else None), stats=stats)
        finally:
            if bar is not None:
                bar.close()
        wall = time.perf_counter() - t0
    images = film.images()
    # The run folder is made now, not before the work: an error on the way leaves no empty folder.
    no_run_dir = None
    try:
        out = opts.out or default_out(path)
    except OSError as e:  # it cannot be made any more (checked before the work): write to a rescue folder
        out = os.path.join(rescue_dir(), "render.exr")
        no_run_dir = (f"could not make a run folder in runs{os.sep} ({e.strerror or e}); the render is in "
                      f"{os.path.dirname(out)}{os.sep} instead")
    stem = out[:-4]
    chash = config_hash(d)
    # spp is the requested count; spp_done / samples_done / interrupted say what the image holds
    # (less after Ctrl-C: spp_done is the mean over the pixels, a fraction when the stop fell mid-pass).
    done = film.samples_done
    spp_done = done / (scene.width * scene.height)
    meta = {"seed": int(seed), "spp": int(spp), "spp_done": int(spp_done) if float(spp_done).is_integer()
            else float(spp_done), "samples_done": int(done), "interrupted": int(bool(stats.interrupted)),
            "mode": mode, "config_hash": chash, "config": os.path.abspath(path),
            "renderer": f"nlnrc-style {__version__}"}
    png_path = stem + ".png"
    report_path = os.path.join(os.path.dirname(out), "report.json") if opts.out is None else stem + ".report.json"
    config_out = stem + ".config.yaml" if opts.out else os.path.join(os.path.dirname(out), "config.yaml")
    # The resolved config, self-contained: a run config carries its scene inline.
    resolved_cfg = {**d["run"], "scene": d["scene"]} if "run" in d else d["scene"]
    s = stats.as_dict()
    rays = s["rays_total"]
    report = {
        "config": os.path.abspath(path), "config_hash": chash, "seed": seed, "spp": spp,
        "width": scene.width, "height": scene.height, "mode": mode,
        "scene": scene.summary(), "warnings": scene.warnings,
        "interrupted": stats.interrupted, "samples_done": film.samples_done, "samples_requested": total,
        "timings_s": {"load": t_load, **({} if run.prepass_seconds is None else {"prepass": run.prepass_seconds}),
                      "kernel_warm_up": t_warm, "render": wall, **s["timings_s"]},
        "rays": s["rays"], "rays_total": rays,
        "rays_per_s": rays / wall if wall > 0 else 0.0,
        "samples_per_s": film.samples_done / wall if wall > 0 else 0.0,
        "counters": {"nan_caught": s["nan_caught"], "vertices": s["vertices"],
                     "nonfinite_pixels": film.nonfinite_pixels},
        "image_mean_rgb": images["rgb"].reshape(-1, 3).mean(axis=0).tolist(),
        **({"path_tree": {"tree_nodes_per_sample": float(images["tree_nodes"].mean()),
                          "style_evals_per_sample": float(images["style_evals"].mean()),
                          "inner_samples": pt.exact.inner_samples, "estimator": pt.exact.estimator,
                          "styles": {n: s.name for n, s in zip(pt.styleset.names, pt.styleset.styles, strict=True)},
                          "theta_fields": sorted(pt.needs)}} if mode == "exact" else {}),
        **({"tone": pt.styling.lifter.report()} if "lifted_s" in getattr(pt, "needs", ()) else {}),
        **extra_report,
        "outputs": {"exr": out, "png": png_path, "report": report_path},
    }
    config_text = yaml.safe_dump(resolved_cfg, sort_keys=False)

    writing = [out]  # the file being written, for the message

    def write_all(where):
        """Write every output, each at ``where(path)``, all or none (a failure leaves the targets as
        they were, not a new EXR beside an earlier run's PNG and report)."""
        o = report["outputs"] = {"exr": where(out), "png": where(png_path), "report": where(report_path)}
        with all_or_nothing():
            for target, fn, arg in ((o["exr"], write_exr, (images, meta)), (o["png"], write_png, (images["rgb"],)),
                                    (where(config_out), write_text, (config_text,)),
                                    (o["report"], write_json, (report,))):
                writing[0] = target
                fn(target, *arg)

    try:
        write_all(lambda p: p)
    except OSError as e:  # full disk, a folder gone read-only...: keep the result where it can be written
        failed, why = writing[0], e.strerror or str(e)
        try:
            rescue = rescue_dir()
            write_all(lambda p: os.path.join(rescue, os.path.basename(p)))
        except OSError as e2:
            raise OutputError(f"could not write {failed} ({why}), nor a copy in a temporary folder "
                              f"({e2.strerror or e2}): the render is lost") from None
        raise OutputError(f"could not write {failed} ({why}); the render is in {rescue}{os.sep} instead") from None
    if no_run_dir is not None:
        raise OutputError(no_run_dir)
    return report
