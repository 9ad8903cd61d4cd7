"""``compare --workers N`` / ``--cluster ADDRESS``: the comparison's renders as Ray tasks.

- The reference renders as tasks of whole pixels (:func:`nlnrc_style.cluster.render_distributed`),
  bit-identical to the one-process reference.
- Each exact budget (inner-sample setting x spp) is one task, and the cached side is one task
  for its whole chain of training budgets (each budget continues the last). Every budget is
  timed inside its task, on the one CPU the task holds (tracing threads 1, torch threads 1), so
  exact and cached are timed alike; their images are the one-process compare's (the exact ones
  bit for bit), their seconds those of one CPU.
- The session (scene, meshes, styles, prepass results) goes to the workers through Ray's object
  store; the cached task trains in a scratch folder of its worker and sends back the checkpoint
  and loss curve, which the driver writes into the run folder.
"""

from __future__ import annotations

import functools
import os
import tempfile
import time

from nlnrc_style import cluster
from nlnrc_style.integrators import PathTreeIntegrator
from nlnrc_style.outputs import atomic_path, progress_bar

from .session import Session


def reference_integrator(exact, run):
    """The reference's path tree on ``run`` with the exact settings ``exact`` (a task factory)."""
    return PathTreeIntegrator(run.scene, run.tracer, run.styleset, exact)


def reference_on_ray(session: Session, exact, ray_opts, progress: bool = True, log=None) -> tuple[dict, float]:
    """The compare's reference as Ray tasks: (images, wall seconds)."""
    from .compare import REFERENCE_SEED_OFFSET

    workers, address = ray_opts
    bar = None
    if progress:
        def bar(total):
            return progress_bar(total=total, desc="reference", unit="task")
    t0 = time.perf_counter()
    res = cluster.render_distributed(session.run, functools.partial(reference_integrator, exact), workers, address,
                                     progress=bar, spp=session.side.compare.reference_spp,
                                     seed=session.seed + REFERENCE_SEED_OFFSET, log=log)
    return res.film.images(), time.perf_counter() - t0 - res.start_seconds


def one_cpu(session: Session) -> Session:
    """A task's session on the one CPU it holds: one tracing thread, one torch thread."""
    session.run.threads = 1
    session.side.training.threads = 1
    return session


def warm_up_training(session: Session) -> None:
    """One untimed iteration of a throwaway trainer: a fresh worker loads the kernels and torch
    there (the cache is seeded when made, so a later trainer starts from the same state)."""
    from .trainer import Trainer

    with tempfile.TemporaryDirectory(prefix="nlnrc-warm-up-") as tmp:
        Trainer(session, tmp).iterate()


def exact_task(session: Session, ns: list[int], spp: int):
    """One exact budget (a task): :func:`~.compare.exact_budget` on one CPU."""
    from .compare import exact_budget

    return exact_budget(one_cpu(session), ns, spp)


def cached_task(session: Session):
    """The cached chain (a task): :func:`~.compare.cached_chain` on one CPU, trained in a scratch
    folder. Returns (its [(entry, images)], {path relative to the run folder: bytes})."""
    from .compare import cached_chain

    session = one_cpu(session)
    # Untimed: the one-process compare loads the kernels and torch in its exact renders, before.
    warm_up_training(session)
    with tempfile.TemporaryDirectory(prefix="nlnrc-compare-") as tmp:
        out = cached_chain(session, tmp, progress=False, log=lambda m: None)
        files = {}
        for root, _, names in os.walk(tmp):
            for n in names:
                p = os.path.join(root, n)
                with open(p, "rb") as f:
                    files[os.path.relpath(p, tmp)] = f.read()
    return out, files


def budgets_on_ray(session: Session, run_dir: str, ray_opts, log=print, progress: bool = True):
    """Every exact budget and the cached chain as Ray tasks, all submitted at once; the cached
    task's files are written into ``run_dir``. Returns [(entry, images)] in the one-process
    compare's order (exact budgets, then the cached ones)."""
    from .compare import exact_budgets

    workers, address = ray_opts
    ray = cluster.connect(workers, address)
    ref = cluster.put_run(ray, session, session.run)
    ex = ray.remote(num_cpus=1, max_retries=cluster.TASK_RETRIES)(exact_task)
    ca = ray.remote(num_cpus=1, max_retries=cluster.TASK_RETRIES)(cached_task)
    budgets = exact_budgets(session)
    refs = [ca.remote(ref)] + [ex.remote(ref, ns, spp) for ns, spp in budgets]  # the longest task first
    log(f"budgets: {len(budgets)} exact renders and the cached chain as {len(refs)} Ray tasks, one CPU each")
    bar = progress_bar(total=len(refs), desc="budgets", unit="task") if progress else None
    try:
        results = cluster.run_tasks(ray, refs, "compare budget", progress=bar.update if bar is not None else None)
    finally:
        if bar is not None:
            bar.close()
    cached, files = results[0]
    for rel, data in files.items():
        with atomic_path(os.path.join(run_dir, rel)) as tmp, open(tmp, "wb") as f:
            f.write(data)
    return list(results[1:]) + list(cached)
