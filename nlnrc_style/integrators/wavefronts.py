"""Whole wavefronts on the worker threads, for the path tree when its vertices carry per-path
blocks (the auxiliary frames of feature lines).

The path tree runs a wavefront's general-route vertices in the calling thread, each stage a
parallel kernel or a pooled tracer call; with auxiliary frames those vertices are most of the
work, and the gaps between stages leave a core idle. Here, as the base tracer does with its
parts, each worker thread traces whole wavefronts to their end with serial kernels, while the
calling thread adds the finished ones to the film in sample order. A wavefront thread has its own
block pool (a copy of the block spec, so a wavefront's camera stays its own), its own stats and a
single-thread :class:`~.base.Workers` (its plain parts run in it). Paths depend on their keys
only and the film adds wavefronts in order, so the image is bit for bit the one-thread render's
(tested).
"""

from __future__ import annotations

import copy
import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from ..kernels import serial_kernels
from .base import Workers, add_part, drop_pending
from .batch import Blocks
from .stats import RenderStats


class _Local(threading.local):
    """Per-thread overrides of an integrator's ``blocks``, ``stats`` and ``workers``."""

    blocks = stats = workers = None


def thread_attr(name: str) -> property:
    """An attribute that a wavefront thread can override for itself (:func:`run_wavefronts`);
    elsewhere, and when it does not, the integrator's own value."""
    slot = "_" + name

    def get(self):
        local = self.__dict__.get("_thread_local")
        value = getattr(local, name, None) if local is not None else None
        return self.__dict__.get(slot) if value is None else value

    def put(self, value):
        self.__dict__[slot] = value

    return property(get, put)


def run_wavefronts(owner, film, total: int, step: int, spp: int, seed: int, progress) -> None:
    """Add the ``total`` samples to ``film`` in wavefronts of ``step`` samples, traced to their end
    on ``owner.workers.n`` threads, at most two per thread in flight; ``owner``'s stats get every
    wavefront's (stage seconds divided by the number of threads)."""
    n = owner.workers.n
    local = owner.__dict__.setdefault("_thread_local", _Local())
    shared_blocks, stats = owner.blocks, owner.stats

    def wavefront(a: int, b: int):
        if local.blocks is None:
            local.blocks = Blocks(shared_blocks.spec)
            local.workers = Workers(1)
        # The spec as it is now (tests change its settings), with a camera of this thread's own.
        local.blocks.spec = copy.copy(shared_blocks.spec)
        local.stats = RenderStats()
        try:
            out = owner.trace_samples(np.arange(a, b), spp, seed)
            return out, local.stats
        finally:
            local.stats = None

    pool = owner.__dict__.get("_wave_pool")
    if pool is None:
        pool = owner.__dict__["_wave_pool"] = ThreadPoolExecutor(n, initializer=serial_kernels)
    starts = iter(range(0, total, step))
    pending = []

    def submit():
        a = next(starts, None)
        if a is not None:
            pending.append((a, min(total, a + step), pool.submit(wavefront, a, min(total, a + step))))

    for _ in range(2 * n):
        submit()
    try:
        while pending:
            a, b, fut = pending.pop(0)
            out, st = fut.result()
            submit()
            add_part(film, stats, a, b, out, (st.timings, st.rays, st.vertices), st.nan_caught, n, progress)
    finally:
        drop_pending([f for _, _, f in pending])
