"""Cornell box throughput: nlnrc-style vs raw embreex vs Mitsuba 3 scalar_rgb, in one run.

Renders the built-in Cornell box (256x256, 64 spp, max_depth 8) and prints samples/s and rays/s.
Then traces the same rays the renderer traced with embreex alone (64k chunks on 2 threads) and
prints the ratio. The rays come from one more, untimed render with the same seed: every 4th ray
of every call is recorded and replayed 4 times, so the mix of camera, bounce and shadow rays is
the render's.
When ``mitsuba`` is installed it renders the same scene dict with ``scalar_rgb`` and prints the
time ratio and the image difference.

    python benchmarks/bench_cornell.py [--spp 64] [--size 256] [--repeat 5] [--no-mitsuba]

Each renderer's time is the best of ``--repeat`` runs; the path tracer's and raw embreex's runs
alternate.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ThreadPoolExecutor

import numpy as np

from nlnrc_style import tracing
from nlnrc_style.integrators import PathTracer, RenderStats
from nlnrc_style.render import BUILTIN_DIR
from nlnrc_style.scene.loader import load_scene_dict, read_config_file


class RecordingTracer:
    """Wraps a tracer and keeps every ``stride``-th ray of every call, so the recorded set has the
    same mix of camera, bounce and shadow rays (and depths) as the whole render."""

    def __init__(self, inner, stride=4):
        self.inner, self.stride = inner, stride
        self.threads = getattr(inner, "threads", 1)
        self.tri_offset = inner.tri_offset
        self.closest, self.shadow = [], []

    def intersect_raw(self, o, d, tmax=None):
        k = self.stride
        t = np.full(len(o), np.inf, np.float32) if tmax is None else tmax
        self.closest.append((o[::k].copy(), d[::k].copy(), np.asarray(t)[::k].copy()))
        return self.inner.intersect_raw(o, d, tmax)

    def occluded(self, o, d, tmax, scratch_tmax=False, serial=False):
        k = self.stride
        self.shadow.append((o[::k].copy(), d[::k].copy(), tmax[::k].copy()))
        return self.inner.occluded(o, d, tmax, scratch_tmax, serial=serial)


class RawEmbree:
    """embreex alone (one TriangleMesh per shape, as the tracer has them) on the recorded rays,
    ``chunk``-ray calls on ``threads`` threads; the scene and the pool are made once."""

    def __init__(self, scene, recorded, threads=2, chunk=tracing.CHUNK):
        from embreex import rtcore_scene as rtcs
        from embreex.mesh_construction import TriangleMesh

        self.es = rtcs.EmbreeScene()
        for s in scene.shapes:
            TriangleMesh(self.es, np.ascontiguousarray(scene.tri_p[s.tri_start:s.tri_start + s.tri_count], np.float32))
        self.es.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))
        self.closest = self._prep(recorded.closest)
        self.shadow = self._prep(recorded.shadow)
        self.pool = ThreadPoolExecutor(threads)
        self.chunk = chunk

    @staticmethod
    def _prep(lst):
        return tuple(np.concatenate([x[k] for x in lst]).astype(np.float32) for k in range(3))

    def _run_all(self, rays, total, occluded):
        o, d, t = rays
        done = 0
        while done < total:
            n = min(len(o), total - done)
            jobs = []
            for a in range(0, n, self.chunk):
                b = min(n, a + self.chunk)
                if occluded:
                    jobs.append(self.pool.submit(self.es.run, o[a:b], d[a:b], dists=t[a:b].copy(), query="OCCLUDED"))
                else:
                    jobs.append(self.pool.submit(self.es.run, o[a:b], d[a:b], dists=t[a:b].copy(), output=1))
            for j in jobs:
                j.result()
            done += n

    def time(self, total_closest, total_shadow):
        """Seconds for (closest-hit, occluded) queries, the recorded rays replayed up to the totals."""
        t0 = time.perf_counter()
        self._run_all(self.closest, total_closest, False)
        t1 = time.perf_counter()
        self._run_all(self.shadow, total_shadow, True)
        t2 = time.perf_counter()
        return t1 - t0, t2 - t1


def mitsuba_render(scene_dict, spp, repeat=1):
    try:
        import mitsuba as mi
    except ImportError:
        return None
    mi.set_variant("scalar_rgb")
    T = mi.ScalarTransform4f
    d = mi.cornell_box()
    d["sensor"]["film"]["rfilter"] = {"type": "box"}
    d["sensor"]["film"]["width"] = scene_dict["sensor"]["film"]["width"]
    d["sensor"]["film"]["height"] = scene_dict["sensor"]["film"]["height"]
    d["sensor"]["sampler"]["sample_count"] = spp
    d["integrator"]["max_depth"] = scene_dict["integrator"]["max_depth"]
    del T
    sc = mi.load_dict(d)
    mi.render(sc, spp=1)  # warm up
    best = None
    for _ in range(repeat):
        t0 = time.perf_counter()
        img = np.array(mi.render(sc, spp=spp))
        t = time.perf_counter() - t0
        best = t if best is None else min(best, t)
    return img, best


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--spp", type=int, default=64)
    ap.add_argument("--size", type=int, default=256)
    ap.add_argument("--no-mitsuba", action="store_true")
    ap.add_argument("--repeat", type=int, default=5, help="runs per renderer; the best time counts")
    args = ap.parse_args(argv)

    d = read_config_file(os.path.join(BUILTIN_DIR, "cornell-box.yaml"))
    d["sensor"]["film"]["width"] = d["sensor"]["film"]["height"] = args.size
    d["integrator"]["max_depth"] = 8
    scene = load_scene_dict(d)
    embree = tracing.EmbreeTracer(scene)
    pt = PathTracer(scene, embree)
    pt.render(1, 1)  # compile kernels / warm caches outside the timing
    # One render (same seed, so the same rays), untimed, recording rays for the raw replay.
    tracer = RecordingTracer(embree)
    rec_img = PathTracer(scene, tracer).render(args.spp, 0).images()["rgb"]
    n_samples = args.size * args.size * args.spp
    # Best of ``--repeat`` runs for both, the renderer and raw embreex alternating, so a slow
    # spell of the shared machine slows both alike; the least disturbed run of each counts.
    raw_embree = RawEmbree(scene, tracer)
    wall, raw, walls = None, [], []
    for _ in range(args.repeat):
        stats = RenderStats()
        t0 = time.perf_counter()
        film = pt.render(args.spp, 0, stats=stats)
        t = time.perf_counter() - t0
        walls.append(t)
        if wall is None or t < wall:
            wall, best_stats = t, stats
        rays = dict(stats.rays)
        n_closest = rays.get("camera", 0) + rays.get("bounce", 0)
        n_shadow = rays.get("shadow", 0)
        raw.append(raw_embree.time(n_closest, n_shadow))
    stats = best_stats
    img = film.images()["rgb"]
    assert np.array_equal(rec_img, img), "the recording render traced other rays"
    n_rays = n_closest + n_shadow
    print(f"nlnrc-style: {args.size}x{args.size}, {args.spp} spp, max_depth 8: {wall:.2f} s, "
          f"{n_samples / wall / 1e6:.3f} M samples/s, {n_rays / wall / 1e6:.2f} M rays/s "
          f"({n_rays / n_samples:.2f} rays/sample)")
    print("  stage seconds: " + ", ".join(f"{k} {v:.2f}" for k, v in stats.timings.items()))
    mean = img.reshape(-1, 3).mean(axis=0)
    print(f"  image mean RGB: {mean[0]:.5f} {mean[1]:.5f} {mean[2]:.5f}")

    tc, ts = min(raw, key=sum)
    raw_rate = n_rays / (tc + ts)
    print(f"raw embreex on the same {n_rays / 1e6:.2f} M rays ({tc:.2f} s closest, {ts:.2f} s occluded): "
          f"{raw_rate / 1e6:.2f} M rays/s")
    ratio = (n_rays / wall) / raw_rate
    print(f"path tracer rays/s / raw embreex rays/s = {ratio:.2f} (target >= 0.60)")
    pairs = [sum(r) / w for w, r in zip(walls, raw, strict=True)]
    print("  each run, path tracer s / raw embreex s: "
          + ", ".join(f"{w:.2f}/{sum(r):.2f} = {q:.2f}" for w, r, q in zip(walls, raw, pairs, strict=True))
          + f" (median {np.median(pairs):.2f})")

    if not args.no_mitsuba:
        res = mitsuba_render(d, args.spp, args.repeat)
        if res is None:
            print("mitsuba not installed: skipped the Mitsuba 3 comparison (pip install '.[mitsuba]')")
        else:
            mimg, mwall = res
            mmean = mimg.reshape(-1, 3).mean(axis=0)
            rel = (mean - mmean) / mmean
            print(f"mitsuba scalar_rgb: {mwall:.2f} s, {n_samples / mwall / 1e6:.3f} M samples/s, "
                  f"image mean RGB {mmean[0]:.5f} {mmean[1]:.5f} {mmean[2]:.5f}")
            print(f"  time ratio mitsuba/nlnrc-style = {mwall / wall:.2f} (target >= 1.0)")
            print(f"  image mean difference per channel: {rel[0] * 100:+.3f} % {rel[1] * 100:+.3f} % "
                  f"{rel[2] * 100:+.3f} % (target within 0.5 %)")
            print(f"  per-pixel RMSE {np.sqrt(np.mean((img - mimg) ** 2)):.4f}, "
                  f"mean abs difference {np.mean(np.abs(img - mimg)):.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
