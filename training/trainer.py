"""NL-NRC self-training (Tong and Hachisuka 2025; THEORY.md 2.3-2.4).

Each iteration traces ``paths_per_iter`` full paths from random pixels, predicts I at every
vertex with the current network, builds the bootstrapped targets T_i (non-finite ones dropped),
and takes ``batches_per_iter`` Adam steps on batches drawn with replacement from the vertex
buffer; EMA weights are kept for inference. Checkpoints every K iterations; a run resumes from
its last checkpoint. Same seed, same result.
"""

from __future__ import annotations

import csv
import glob
import os
import time

import numpy as np
import torch

from cache.features import FeatureSpec
from cache.model import NeuralRadianceCache, load_checkpoint, save_checkpoint
from nlnrc_style.integrators import NRCSampler
from nlnrc_style.outputs import atomic_path, progress_bar

from .session import Session


def cache_settings(session: Session, spec: FeatureSpec) -> dict:
    """The ``NeuralRadianceCache.cfg`` that :func:`make_cache` gives this session (defaults filled
    in by :func:`cache.model.cache_cfg`), without building the network."""
    from cache.model import cache_cfg

    c = session.side.cache
    return cache_cfg(spec, c.encoding or spec.default_encoding(c.encodings), c.network, c.loss, c.optimizer,
                     c.factorize, c.split_direct)


def make_cache(session: Session) -> NeuralRadianceCache:
    c = session.side.cache
    spec = FeatureSpec.for_scene(session.scene, session.styleset)
    cfg = cache_settings(session, spec)
    return NeuralRadianceCache(spec, cfg["encoding"], cfg["network"], cfg["loss"], cfg["optimizer"], seed=c.seed,
                               bfloat16=session.side.cached.bfloat16, factorize=cfg["factorize"],
                               split_direct=cfg["split_direct"])


def _rows(v, i):
    """Rows i of a tensor, of each tensor of a tuple, or None."""
    if v is None:
        return None
    return tuple(a[i] for a in v) if isinstance(v, tuple) else v[i]


class Trainer:
    """Parameters
    ----------
    session : Session
    run_dir : where checkpoints/, loss.csv and loss.png go
    cache : an existing cache to continue (default: a new one)
    """

    def __init__(self, session: Session, run_dir: str, cache: NeuralRadianceCache | None = None):
        self.s = session
        self.run_dir = run_dir
        t = session.side.training
        torch.set_num_threads(t.threads)
        self.cache = cache or make_cache(session)
        self.sampler = NRCSampler(session.scene, session.tracer, session.styleset, session.cfg.exact,
                                  split_direct=self.cache.split_direct)
        self.iteration = 0
        self.history: list[dict] = []
        self.train_seconds = 0.0

    # -- checkpoints ----------------------------------------------------------------------------
    def checkpoint_path(self) -> str:
        return os.path.join(self.run_dir, "checkpoints", f"step-{self.cache.step:09d}.ckpt")

    def save(self, plot: bool = True) -> str:
        """Checkpoint and loss.csv; loss.png too unless ``plot`` is False (the periodic saves skip
        the plot, which costs more than the checkpoint)."""
        path = self.checkpoint_path()
        save_checkpoint(path, self.cache, self.s.scene_hash, self.s.resolved,
                        {"iteration": self.iteration, "history": self.history, "train_seconds": self.train_seconds})
        self.write_curve(plot)
        return path

    def resume(self) -> str | None:
        """Continue from the newest checkpoint in run_dir/checkpoints (None if there is none)."""
        ckpts = sorted(glob.glob(os.path.join(self.run_dir, "checkpoints", "step-*.ckpt")))
        if not ckpts:
            return None
        spec = FeatureSpec.for_scene(self.s.scene, self.s.styleset)
        cache, st = load_checkpoint(ckpts[-1], spec, self.s.scene_hash, bfloat16=self.s.side.cached.bfloat16,
                                    cache_cfg=cache_settings(self.s, spec))  # refuses a changed cache
        self.cache = cache
        self.iteration = st["extra"]["iteration"]
        self.history = st["extra"]["history"]
        self.train_seconds = st["extra"].get("train_seconds", 0.0)
        return ckpts[-1]

    # -- training -------------------------------------------------------------------------------
    def iterate(self) -> dict:
        """One training iteration; returns its log row. The run's prepasses run first if they
        have not (once per run: the cached and exact renders of the run share their results)."""
        self.s.run.run_prepass()
        t = self.s.side.training
        t0 = time.perf_counter()
        tp = self.sampler.training_paths(t.paths_per_iter, t.seed, self.iteration)
        x = torch.from_numpy(self.cache.spec.build(tp.records))
        fac = self.cache.factors(tp.records)
        static = self.cache.static_features(x)  # fixed encodings, once per iteration
        pred = self.cache.predict(x, use_ema=False, factors=fac, static=static).numpy().astype(np.float64)
        T = self.sampler.targets(tp, pred, self.td_lambda(), t.through_smooth)
        ok = np.all(np.isfinite(T), axis=1)
        p = self.draw_weights(tp, pred)
        y = torch.from_numpy(T[ok].astype(np.float32))
        x, fac, static = (_rows(v, torch.from_numpy(ok)) for v in (x, fac, static))
        gen = np.random.default_rng([t.seed, self.iteration])
        cdf = None
        if p is not None and len(y) and p[ok].sum() > 0.0:
            cdf = np.cumsum(p[ok])
            cdf /= cdf[-1]
        losses = []
        for _ in range(t.batches_per_iter):
            m = min(t.batch_size, len(y)) if len(y) else 0
            pick = gen.integers(0, len(y), m) if cdf is None else np.minimum(np.searchsorted(cdf, gen.random(m)),
                                                                             len(y) - 1)
            idx = torch.from_numpy(pick)
            if len(idx):
                losses.append(self.cache.train_step(x[idx], y[idx], _rows(fac, idx), _rows(static, idx)))
        dt = time.perf_counter() - t0
        self.train_seconds += dt
        self.iteration += 1
        row = {"iteration": self.iteration, "step": self.cache.step, "loss": float(np.mean(losses)) if losses else 0.0,
               "lr": self.cache.lr(), "vertices": int(len(ok)), "dropped": int((~ok).sum()), "seconds": dt,
               "train_seconds": self.train_seconds}
        self.history.append(row)
        return row

    def td_lambda(self) -> float:
        """lambda of this iteration's targets: ``td_lambda``, falling linearly to 0 over
        ``td_lambda_iterations`` when that is set."""
        t = self.s.side.training
        if t.td_lambda_iterations <= 0:
            return t.td_lambda
        return t.td_lambda * max(0.0, 1.0 - self.iteration / t.td_lambda_iterations)

    def draw_weights(self, tp, pred: np.ndarray) -> np.ndarray | None:
        """(n,) relative probabilities of drawing each training vertex into a batch
        (``training.query_boost``, ``training.sensitivity_boost``, ``training.through_smooth``);
        None: uniform."""
        t = self.s.side.training
        # a styled smooth vertex is trained: its parent's target still reads g(cache) there
        smooth = self.sampler.traced_through(tp) if t.through_smooth else None
        if smooth is not None and not smooth.any():
            smooth = None
        if t.query_boost == 1.0 and t.sensitivity_boost == 0.0 and smooth is None:
            return None
        w = np.ones(len(pred))
        c = self.s.side.cached
        q = self.sampler.query_vertices(tp, c.gather, c.gather_glossy)
        if smooth is not None:  # only where the cached render queries them
            w[smooth & ~q] = 0.0
        if t.query_boost != 1.0:
            boost = t.query_boost
            if boost == "auto":  # half of the draws (of the drawable vertices) on the query vertices
                drawn = w > 0.0
                share = q[drawn].mean() if np.any(drawn) else 1.0
                boost = max(1.0, (1.0 - share) / share) if share > 0 else 1.0
            w[q] *= boost
        if t.sensitivity_boost > 0.0:
            w *= 1.0 + t.sensitivity_boost * np.minimum(self.sampler.sensitivity(tp, pred), 10.0)
        return w

    def run(self, iterations: int | None = None, progress: bool = True, log=print) -> list[dict]:
        """Train until ``iterations`` (default: the config's) are done, checkpointing every K."""
        t = self.s.side.training
        target = iterations if iterations is not None else t.iterations
        self.s.run.run_prepass()  # before the loop: Ctrl-C here saves no checkpoint
        bar = None
        if progress:  # a bar on a terminal, a few plain lines in a log
            bar = progress_bar(total=target, desc="train", unit="it", initial=self.iteration)
        try:
            while self.iteration < target:
                row = self.iterate()
                if bar is not None:
                    bar.update(1)
                    bar.set_postfix(loss=f"{row['loss']:.4f}", lr=f"{row['lr']:.1e}")
                if self.iteration % t.checkpoint_every == 0:
                    self.save(plot=False)
        except KeyboardInterrupt:
            path = self.save()
            log(f"interrupted: saved {path}; continue with --resume")
            raise
        finally:
            if bar is not None:
                bar.close()
        return self.history

    def write_curve(self, plot: bool = True) -> None:
        """loss.csv and (with ``plot``) loss.png in the run directory."""
        if not self.history:
            return
        os.makedirs(self.run_dir, exist_ok=True)
        path = os.path.join(self.run_dir, "loss.csv")
        with atomic_path(path) as tmp:
            with open(tmp, "w", newline="") as f:
                w = csv.DictWriter(f, fieldnames=list(self.history[0]))
                w.writeheader()
                w.writerows(self.history)
        if not plot:
            return
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(5, 3.2), dpi=100)
        ax.semilogy([r["iteration"] for r in self.history], [max(r["loss"], 1e-12) for r in self.history])
        ax.set_xlabel("iteration")
        ax.set_ylabel("relative L2 loss")
        ax.grid(True, alpha=0.3)
        fig.tight_layout()
        with atomic_path(os.path.join(self.run_dir, "loss.png")) as tmp:
            fig.savefig(tmp, format="png")
        plt.close(fig)
