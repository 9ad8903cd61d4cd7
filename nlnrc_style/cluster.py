"""Renders spread over Ray workers, bit-identical to a one-process render.

A render's samples are numbered ``flat = pixel * spp + sample`` and every random number is a pure
function of the seed, that index and the dimension (:mod:`nlnrc_style.rng`). A distributed render
cuts the image into tasks of whole pixels (:func:`pixel_tasks`); each task renders its pixels
into a film of its own, in the same order of block sums as the one-process
:class:`~nlnrc_style.film.Film`, and the driver copies each task's pixels into the full film. A
pixel's sums therefore see the same additions in the same order whatever the number of workers
or tasks and whatever order the tasks finish in.

The resolved run (scene with its meshes and textures, styles, prepass results) travels to the
workers through Ray's object store, once per render: no worker reads the config or a mesh file.
A worker process keeps the last run it unpacked, its BVH and warmed-up integrator, for the later
tasks of the same render.

Ray is optional (the ``cluster`` extra) and imported only here, on first use. Local by default
(``workers`` CPUs on this machine); ``address`` (``--cluster``) or ``RAY_ADDRESS`` joins a
running cluster.
"""

from __future__ import annotations

import contextlib
import os
import time
import uuid
from dataclasses import dataclass, field

import numpy as np

from .errors import ConfigError, NlnrcError
from .film import Film
from .integrators import RenderStats

#: Tasks per worker: enough that a slow or retried task does not leave the others idle for long,
#: few enough that each task's start (unpacking the run on a new worker) stays small.
TASKS_PER_WORKER = 4
#: Retries of a task whose worker process died (Ray's ``max_retries``; errors of our code are
#: not retried: they would fail again).
TASK_RETRIES = 3


class ClusterError(NlnrcError):
    """A distributed run could not start or a task failed (one line; exit status 1)."""

    status = 1


class ClusterInterrupted(NlnrcError):
    """Ctrl-C during a distributed run: the unfinished tasks were cancelled and nothing was
    written. ``finished`` of ``total`` tasks had finished (exit status 130)."""

    status = 130

    def __init__(self, finished: int, total: int, what: str):
        self.finished, self.total = finished, total
        super().__init__(f"interrupted: {finished} of {total} {what} tasks had finished; the unfinished ones were "
                         "cancelled and nothing was written")


def ray_module():
    """The ``ray`` package, or a one-line error saying how to install it."""
    try:
        import ray
    except ImportError:
        raise ConfigError("needs Ray, which is not installed (pip install 'nlnrc-style[cluster]')",
                          "--workers") from None
    return ray


def connect(workers: int | None, address: str | None = None):
    """Join the Ray cluster at ``address`` (else ``RAY_ADDRESS``), or start a local one with
    ``workers`` CPUs; a Ray already initialised in this process is used as it is. Returns the
    ``ray`` module."""
    ray = ray_module()
    if ray.is_initialized():
        return ray
    address = address or os.environ.get("RAY_ADDRESS") or None
    kw = dict(include_dashboard=False, log_to_driver=False, configure_logging=True, logging_level="ERROR")
    try:
        if address:
            ray.init(address=address, **kw)
        else:
            ray.init(num_cpus=workers or os.cpu_count() or 1, **kw)
    except Exception as e:  # ConnectionError, RuntimeError, ValueError of a bad address...
        why = " ".join(str(e).split()) or type(e).__name__
        where = f"the Ray cluster at {address}" if address else "a local Ray instance"
        raise ClusterError(f"could not start or join {where}: {why}") from None
    return ray


def check_workers(workers: int | None, source: str = "--workers") -> None:
    if workers is not None and workers < 1:
        raise ConfigError(f"must be >= 1, got {workers}", source)


def check_ray_options(workers: int | None) -> None:
    """The ``--workers`` count is valid and Ray is installed: one line before any work."""
    check_workers(workers)
    ray_module()


def pixel_tasks(n_pixels: int, n_tasks: int) -> list[tuple[int, int]]:
    """[0, n_pixels) cut into ``n_tasks`` ranges of whole pixels, of equal size within one pixel
    (fewer when there are fewer pixels)."""
    k = max(1, min(n_tasks, n_pixels))
    cuts = [n_pixels * i // k for i in range(k + 1)]
    return [(a, b) for a, b in zip(cuts[:-1], cuts[1:], strict=True) if b > a]


@dataclass
class FilmPart:
    """The per-pixel sums of pixels [p0, p1) of a film (the arrays of
    :class:`~nlnrc_style.film.Film`, rows p0..p1-1) and the stats of the task that made them."""

    p0: int
    p1: int
    rgb: np.ndarray
    albedo: np.ndarray
    normal: np.ndarray
    depth: np.ndarray
    count: np.ndarray
    shape_id: np.ndarray
    extra: dict
    stats: dict
    seconds: float
    pid: int
    host: str = ""
    timings: dict = field(default_factory=dict)

    def into(self, film: Film) -> None:
        """Copy these pixels into the full ``film``."""
        s = slice(self.p0, self.p1)
        film.rgb[s], film.albedo[s], film.normal[s] = self.rgb, self.albedo, self.normal
        film.depth[s], film.count[s], film.shape_id[s] = self.depth, self.count, self.shape_id
        for k, v in self.extra.items():
            film.extra[k][s] = v


def render_pixels(integrator, width: int, height: int, spp: int, seed: int, p0: int, p1: int,
                  batch: int | None = None) -> tuple[Film, RenderStats]:
    """Pixels [p0, p1) of a ``width`` x ``height`` render, in a film of p1 - p0 pixels: the same
    wavefronts of whole blocks as :meth:`~nlnrc_style.integrators.base.Integrator.render`, so each
    pixel's sums are bit-identical to a one-process render's."""
    stats = RenderStats()
    integrator.stats = stats
    part = Film(p1 - p0, 1, spp, integrator.film_extras)
    blk = part.block
    step = max(blk, ((batch or integrator.batch_size) // blk) * blk)
    start, end = p0 * spp, p1 * spp
    for a in range(start, end, step):
        b = min(end, a + step)
        out = integrator.trace_samples(np.arange(a, b), spp, seed)
        part.add(a - start, *out)
        stats.samples += b - a
    return part, stats


# -- the worker side ---------------------------------------------------------------------------
#: The last run a worker process unpacked: (job id, integrator).
_WORKER_JOB: dict = {}


def _worker_integrator(job: str, run, factory):
    """The integrator of ``job`` in this worker process, made (BVH, prepass results bound, kernels
    warmed up) by the first task of the job that runs here."""
    if _WORKER_JOB.get("job") != job:
        _WORKER_JOB.clear()
        run.threads = 1  # a task is one CPU of the cluster
        integ = factory(run)
        integ.warm_up()
        _WORKER_JOB.update(job=job, integrator=integ)
    return _WORKER_JOB["integrator"]


def render_task(job: str, run, factory, width: int, height: int, spp: int, seed: int, p0: int, p1: int,
                before=None) -> FilmPart:
    """One task: pixels [p0, p1) of the render of ``run`` (a
    :class:`~nlnrc_style.resolved_run.ResolvedRun`, from the object store) with the integrator
    ``factory(run)``. ``before(p0)``, when given, runs first (the fault tests kill the worker
    there)."""
    import socket

    if before is not None:
        before(p0)
    t0 = time.perf_counter()
    integ = _worker_integrator(job, run, factory)
    lifter = tone_lifter(integ)
    before_counts = None if lifter is None else (lifter.counts.copy(), lifter.extrapolated)
    film, stats = render_pixels(integ, width, height, spp, seed, p0, p1)
    s = stats.as_dict()
    out = {"rays": s["rays"], "vertices": s["vertices"], "nan_caught": s["nan_caught"], "samples": stats.samples}
    if lifter is not None:  # this task's share of the lifter's counters (the worker's lifter outlives it)
        out["tone_counts"] = lifter.counts - before_counts[0]
        out["tone_extrapolated"] = lifter.extrapolated - before_counts[1]
    return FilmPart(p0, p1, film.rgb, film.albedo, film.normal, film.depth, film.count, film.shape_id, film.extra,
                    out, time.perf_counter() - t0, os.getpid(), socket.gethostname(), s["timings_s"])


def tone_lifter(integ):
    """The image-space tone lifter of a path-tree integrator that lifts (its counters go in the
    report), else None."""
    if "lifted_s" not in getattr(integ, "needs", ()):
        return None
    return integ.styling.lifter


# -- the driver side ---------------------------------------------------------------------------
@dataclass
class DistributedResult:
    """What a distributed render gives the driver: the full film, merged stats and per-task facts
    (seconds, worker pid and host) for the report."""

    film: Film
    stats: RenderStats
    tasks: list[dict]
    workers: int
    address: str | None
    #: The integrator made on the driver (its checks ran before any task; its tone lifter holds
    #: the tasks' summed counters).
    integrator: object = None
    #: Seconds spent starting or joining Ray in this call (0 when it was up already).
    start_seconds: float = 0.0


def run_tasks(ray, refs: list, what: str, on_done=None, progress=None) -> list:
    """Wait for the task ``refs`` in whatever order they finish; ``on_done(i, result)`` gets each
    as it arrives and ``progress(1)`` counts it. Ctrl-C cancels the rest
    (:class:`ClusterInterrupted`); a task that raised fails the run in one line
    (:class:`ClusterError`, the other tasks cancelled). Returns the results in task order."""
    index = {r: i for i, r in enumerate(refs)}
    results = [None] * len(refs)
    pending = list(refs)
    done_n = 0
    try:
        while pending:
            ready, pending = ray.wait(pending, num_returns=1)
            for r in ready:
                i = index[r]
                try:
                    results[i] = ray.get(r)
                except ray.exceptions.RayTaskError as e:
                    for p in pending:
                        ray.cancel(p, force=True)
                    cause = e.cause if getattr(e, "cause", None) is not None else e
                    if isinstance(cause, NlnrcError):
                        raise cause from None
                    why = " ".join(str(cause).split()[-30:]) or type(cause).__name__
                    raise ClusterError(f"{what} task {i + 1} of {len(refs)} failed: {type(cause).__name__}: "
                                       f"{why}") from None
                except (ray.exceptions.WorkerCrashedError, ray.exceptions.RayError) as e:
                    for p in pending:
                        ray.cancel(p, force=True)
                    why = " ".join(str(e).split())[:300]
                    raise ClusterError(f"{what} task {i + 1} of {len(refs)} failed after {TASK_RETRIES} retries: "
                                       f"{why}") from None
                done_n += 1
                if on_done is not None:
                    on_done(i, results[i])
                if progress is not None:
                    progress(1)
    except KeyboardInterrupt:
        for p in pending:
            ray.cancel(p, force=True)
        raise ClusterInterrupted(done_n, len(refs), what) from None
    return results


@contextlib.contextmanager
def without_tracer(run):
    """``run`` without its BVH while in the block (an Embree scene does not pickle; each worker
    builds its own from the shipped triangles)."""
    tracer = run.__dict__.pop("tracer", None)
    try:
        yield run
    finally:
        if tracer is not None:
            run.__dict__["tracer"] = tracer


def put_run(ray, obj, run):
    """``obj`` (the run, or an object holding it) in Ray's object store, without the run's BVH."""
    with without_tracer(run):
        return ray.put(obj)


def render_distributed(run, factory, workers: int | None = None, address: str | None = None,
                       tasks: int | None = None, progress=None, before=None, spp: int | None = None,
                       seed: int | None = None, log=None, integrator=None) -> DistributedResult:
    """Render ``run`` with ``factory(run)`` on Ray: ``tasks`` tasks of whole pixels (default
    :data:`TASKS_PER_WORKER` per CPU of the cluster), on a local Ray of ``workers`` CPUs or the
    cluster at ``address``. ``progress(total)``, when given, makes a bar (``update(n)``,
    ``close()``) that counts the finished tasks. The film is bit-identical to
    ``factory(run).render(spp, seed)``'s (see the module docstring); ``spp`` and ``seed`` default
    to the run's. ``integrator``: the driver's own ``factory(run)`` when the caller made it
    already (its checks and film extras; it renders nothing)."""
    check_workers(workers)
    sc = run.scene
    spp = sc.spp if spp is None else spp
    seed = run.seed if seed is None else seed
    # Made here once before any task: a setting the integrator refuses fails now, in one line,
    # and its film extras say what the tasks return.
    driver_integ = factory(run) if integrator is None else integrator
    extras = tuple(driver_integ.film_extras)
    run.run_prepass()  # once, here: its results travel with the run (the tone anchors)
    started = time.perf_counter()
    fresh = not ray_module().is_initialized()
    ray = connect(workers, address)
    start_seconds = time.perf_counter() - started
    n_cpu = int(ray.cluster_resources().get("CPU", workers or 1))
    n_tasks = tasks or TASKS_PER_WORKER * max(n_cpu, 1)
    ranges = pixel_tasks(sc.width * sc.height, n_tasks)
    if log is not None:
        where = address or os.environ.get("RAY_ADDRESS")
        how = (f"joined the Ray cluster at {where}" if where else "started a local Ray") if fresh else "Ray"
        log(f"{how} ({n_cpu} CPUs{f', {start_seconds:.1f} s' if fresh else ''}): {len(ranges)} tasks of "
            f"{sc.width * sc.height // len(ranges)}+ pixels")
    remote = ray.remote(num_cpus=1, max_retries=TASK_RETRIES)(render_task)
    run_ref = put_run(ray, run, run)
    job = uuid.uuid4().hex
    refs = [remote.remote(job, run_ref, factory, sc.width, sc.height, spp, seed, a, b, before)
            for a, b in ranges]
    film = Film(sc.width, sc.height, spp, extras)
    lifter = tone_lifter(driver_integ)
    stats = RenderStats()
    facts = []

    def merge(i, part: FilmPart):
        part.into(film)
        for k, v in part.stats["rays"].items():
            stats.rays[k] += v
        stats.vertices += part.stats["vertices"]
        stats.nan_caught += part.stats["nan_caught"]
        stats.samples += part.stats["samples"]
        if lifter is not None and "tone_counts" in part.stats:
            lifter.counts += part.stats["tone_counts"]
            lifter.extrapolated += part.stats["tone_extrapolated"]
        for k, v in part.timings.items():
            stats.timings[k] += v
        facts.append({"task": i, "pixels": [part.p0, part.p1], "seconds": part.seconds, "pid": part.pid,
                      "host": part.host})

    bar = progress(len(refs)) if progress is not None else None
    try:
        run_tasks(ray, refs, "render", merge, bar.update if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    facts.sort(key=lambda f: f["task"])
    return DistributedResult(film, stats, facts, n_cpu, address or os.environ.get("RAY_ADDRESS") or None,
                             driver_integ, start_seconds)

