"""Counters and stage timings of a render."""

from __future__ import annotations

import time
from collections import defaultdict
from dataclasses import dataclass, field


@dataclass
class RenderStats:
    """Counters and timings of one render (seconds per named stage; stages that run on several
    worker threads at once count their worker-seconds divided by the number of workers)."""

    timings: dict = field(default_factory=lambda: defaultdict(float))
    rays: dict = field(default_factory=lambda: defaultdict(int))
    nan_caught: int = 0
    samples: int = 0
    vertices: int = 0
    interrupted: bool = False

    def as_dict(self) -> dict:
        return {"timings_s": dict(self.timings), "rays": dict(self.rays), "rays_total": sum(self.rays.values()),
                "nan_caught": self.nan_caught, "samples": self.samples, "vertices": self.vertices,
                "interrupted": self.interrupted}


class Timer:
    """``with Timer(stats, name):`` adds the block's seconds to ``stats.timings[name]``."""

    def __init__(self, stats: RenderStats, name: str):
        self.stats, self.name = stats, name

    def __enter__(self):
        self.t0 = time.perf_counter()

    def __exit__(self, *exc):
        self.stats.timings[self.name] += time.perf_counter() - self.t0
