"""``nlnrc-style compare``: exact vs cached on speed and error, written as JSON and HTML.

Renders a reference (an EXR, or an exact render with a high budget), exact renders at several
spp, and cached renders after several training budgets (the cache keeps training between
budgets). Wall time is recorded for each; cached times include all training so far. The error
is relMSE = mean((x - ref)^2 / (ref^2 + 0.01)).
"""

from __future__ import annotations

import base64
import html
import io
import os
import time

import numpy as np

from nlnrc_style.integrators import CachedIntegrator, PathTreeIntegrator, RenderStats
from nlnrc_style.outputs import read_exr_rgb, to_srgb8, write_exr, write_json, write_png, write_text

from .session import Session
from .trainer import Trainer


def rel_mse(img: np.ndarray, ref: np.ndarray) -> float:
    return float(np.mean((img - ref) ** 2 / (ref**2 + 1e-2)))


def _render(integrator, spp, seed):
    st = RenderStats()
    integrator.warm_up()
    t0 = time.perf_counter()
    film = integrator.render(spp, seed, stats=st)
    return film.images(), time.perf_counter() - t0, st


def run_compare(session: Session, run_dir: str, progress: bool = True, log=print) -> dict:
    """Reference, exact and cached renders of ``session``'s run into ``run_dir``; returns the report.
    The styles' prepasses run once (if they have not yet) and every render shares their results."""
    sc, ss, cfg, side = session.scene, session.styleset, session.cfg, session.side
    session.run.run_prepass()
    cmp = side.compare
    os.makedirs(run_dir, exist_ok=True)
    entries = []
    # Reference.
    if cmp.reference_exr:
        ref = read_exr_rgb(cmp.reference_exr)
        if ref.shape[:2] != (sc.height, sc.width):
            from nlnrc_style.errors import ConfigError

            raise ConfigError(f"reference is {ref.shape[1]}x{ref.shape[0]}, render is {sc.width}x{sc.height}",
                              "compare.reference_exr", session.path)
        ref_info = {"exr": cmp.reference_exr}
    else:
        ex = cfg.exact.model_copy(update={"inner_samples": cmp.reference_inner_samples or
                                          [4 * n for n in cfg.exact.inner_samples]})
        log(f"reference: exact, {cmp.reference_spp} spp, inner samples {ex.inner_samples}")
        imgs, t, _ = _render(PathTreeIntegrator(sc, session.tracer, ss, ex), cmp.reference_spp, session.seed + 1000)
        ref = imgs["rgb"]
        ref_info = {"spp": cmp.reference_spp, "inner_samples": ex.inner_samples, "seconds": t}
        write_exr(os.path.join(run_dir, "reference.exr"), imgs)
    write_png(os.path.join(run_dir, "reference.png"), ref)
    # Exact at several budgets, for each inner-sample setting (one curve each).
    settings = cmp.exact_inner_samples or [cfg.exact.inner_samples]
    for ns in settings:
        ex = cfg.exact.model_copy(update={"inner_samples": ns})
        tag = "" if len(settings) == 1 else "N" + "-".join(map(str, ns)) + "-"
        for spp in cmp.exact_spp:
            imgs, t, st = _render(PathTreeIntegrator(sc, session.tracer, ss, ex), spp, session.seed)
            e = {"mode": "exact", "spp": spp, "inner_samples": list(ns), "seconds": t,
                 "rel_mse": rel_mse(imgs["rgb"], ref), "rays": int(sum(st.rays.values())),
                 "image": f"exact-{tag}{spp}spp.png"}
            write_png(os.path.join(run_dir, e["image"]), imgs["rgb"])
            entries.append(e)
            log(f"exact N={ns} {spp:>4} spp: {t:7.2f} s, relMSE {e['rel_mse']:.5f}")
            e["_img"] = imgs["rgb"]
    # Cached after several training budgets.
    trainer = Trainer(session, run_dir)
    for it in sorted(cmp.train_iterations):
        trainer.run(it, progress=progress, log=log)
        ci = CachedIntegrator(sc, session.tracer, ss, cfg.exact, trainer.cache, side.cached.gather)
        imgs, t, st = _render(ci, cmp.cached_spp, session.seed)
        e = {"mode": "cached", "iterations": it, "spp": cmp.cached_spp, "gather": side.cached.gather,
             # Styled smooth chain vertices (glass, mirrors) run the exact side's estimator over these.
             "smooth_inner_samples": list(cfg.exact.inner_samples),
             "train_seconds": trainer.train_seconds, "render_seconds": t, "seconds": trainer.train_seconds + t,
             "rel_mse": rel_mse(imgs["rgb"], ref), "rays": int(sum(st.rays.values())),
             "image": f"cached-{it}it.png"}
        write_png(os.path.join(run_dir, e["image"]), imgs["rgb"])
        entries.append(e)
        e["_img"] = imgs["rgb"]
        log(f"cached {it:>4} it: {e['seconds']:7.2f} s (training {trainer.train_seconds:.2f} s), relMSE "
            f"{e['rel_mse']:.5f}")
    trainer.save()
    for e in entries:
        if e["mode"] == "cached":
            per = {str(list(ns)): exact_at(entries, e["seconds"], ns) for ns in exact_settings(entries)}
            # The best curve at that time (what exact_at without ``only`` gives).
            ex = min((v for v in per.values() if v is not None), default=None)
            e["exact_rel_mse_at_equal_time"] = ex
            e["ratio_to_exact"] = None if ex is None else e["rel_mse"] / ex
            e["ratio_by_exact_setting"] = {k: None if v is None else e["rel_mse"] / v for k, v in per.items()}
            if ex is not None:
                log(f"cached {e['iterations']:>4} it at {e['seconds']:.1f} s: "
                    f"{e['ratio_to_exact']:.3f} x exact's error at equal time")
    prepass = session.run.prepass_seconds
    report = {"config": session.path, "scene_hash": session.scene_hash, "width": sc.width, "height": sc.height,
              **({} if prepass is None else {"timings_s": {"prepass": prepass}}), "reference": ref_info,
              "entries": [{k: v for k, v in e.items() if k != "_img"} for e in entries],
              "conventions": conventions(session),
              "crossover_seconds": crossover(entries), "quarter_error_seconds": crossover(entries, 0.25),
              "by_exact_setting": {str(list(ns)): {"crossover_seconds": crossover(entries, 1.0, ns),
                                                   "quarter_error_seconds": crossover(entries, 0.25, ns)}
                                   for ns in exact_settings(entries)}}
    write_json(os.path.join(run_dir, "report.json"), report)
    write_text(os.path.join(run_dir, "report.html"), html_report(report, entries, ref))
    return report


def conventions(session: Session) -> dict:
    """What both sides estimate, and where the cached render's estimate differs from the exact one's
    at a finite budget (both converge to the same image)."""
    from nlnrc_style.integrators.path_tree import UNBOUNDED_DEPTH, depth_bound

    cfg, side = session.cfg, session.side
    md = depth_bound(session.scene.integrator)
    return {
        "max_depth": None if md == UNBOUNDED_DEPTH else md,  # None: unbounded, Russian roulette on both sides
        "stylize_emitters": cfg.exact.stylize_emitters,  # changes the variance only (control variate)
        "estimator": cfg.exact.estimator,
        "smooth_styled_vertices": f"{cfg.exact.estimator} over inner_samples {list(cfg.exact.inner_samples)} "
                                  "continuations on both sides",
        "rough_first_vertex": ("g(cache(v))" if side.cached.gather == 0 else
                               f"g(mean of {side.cached.gather} one-bounce samples with the cache behind them)")
                              + f"; exact: {cfg.exact.estimator} over N_d full sub-paths",
    }


def _setting(e: dict) -> tuple:
    return tuple(e.get("inner_samples", ()))


def exact_settings(entries: list[dict]) -> list[tuple]:
    """The inner-sample settings of the exact curves, in order of appearance."""
    out = []
    for e in entries:
        if e["mode"] == "exact" and _setting(e) not in out:
            out.append(_setting(e))
    return out


def exact_at(entries: list[dict], t: float, only: tuple | None = None) -> float | None:
    """The exact renders' relMSE at wall time t: each inner-sample setting's curve interpolated
    log-log, the lowest of them (or the curve of setting ``only``). None when no exact render was
    that fast.

    Past its last point a curve is extended with the log-log slope from the last point back to
    the latest one that took at most half as long, and never upward. Two renders with almost the
    same time give a slope that is all timing noise. Without such a point the curve is extended
    flat."""
    best = None
    for ns in exact_settings(entries) if only is None else [tuple(only)]:
        pts = sorted((e["seconds"], e["rel_mse"]) for e in entries
                     if e["mode"] == "exact" and _setting(e) == ns)
        lt, le = np.log([p[0] for p in pts]), np.log([p[1] for p in pts])
        x = np.log(t)
        if x < lt[0]:
            continue
        if x > lt[-1] and len(pts) >= 2:
            far = np.nonzero(lt[:-1] <= lt[-1] - np.log(2.0))[0]
            slope = 0.0
            if len(far):
                k = far[-1]
                slope = min(0.0, float((le[-1] - le[k]) / (lt[-1] - lt[k])))
            v = float(np.exp(le[-1] + slope * (x - lt[-1])))
        else:
            v = float(np.exp(np.interp(x, lt, le)))
        best = v if best is None else min(best, v)
    return best


def crossover(entries: list[dict], factor: float = 1.0, only: tuple | None = None) -> float | None:
    """The first cached budget (seconds) whose error is below ``factor`` x the exact error at equal
    time (:func:`exact_at`, best curve or the curve ``only``); None if none is in the measured range."""
    for e in sorted((e for e in entries if e["mode"] == "cached"), key=lambda e: e["seconds"]):
        ex = exact_at(entries, e["seconds"], only)
        if ex is not None and e["rel_mse"] < factor * ex:
            return float(e["seconds"])
    return None


def _png_b64(img8: np.ndarray) -> str:
    from PIL import Image

    buf = io.BytesIO()
    Image.fromarray(img8).save(buf, format="PNG")
    return base64.b64encode(buf.getvalue()).decode()


def _heat(err: np.ndarray, vmax: float) -> np.ndarray:
    import matplotlib

    cmap = matplotlib.colormaps["inferno"]
    return (cmap(np.clip(err / max(vmax, 1e-12), 0, 1))[..., :3] * 255).astype(np.uint8)


def _plot(entries) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 3.6), dpi=100)
    curves = {}
    for e in entries:
        label = e["mode"] if e["mode"] == "cached" else f"exact, N = {e.get('inner_samples')}"
        curves.setdefault(label, []).append((e["seconds"], e["rel_mse"]))
    for label, pts in curves.items():
        ax.loglog(*zip(*sorted(pts), strict=True), "s-" if label == "cached" else "o-", label=label)
    ax.set_xlabel("wall time (s), training included for cached")
    ax.set_ylabel("relMSE vs reference")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    fig.tight_layout()
    buf = io.BytesIO()
    fig.savefig(buf, format="png")
    plt.close(fig)
    return base64.b64encode(buf.getvalue()).decode()


def html_report(report: dict, entries: list[dict], ref: np.ndarray) -> str:
    """Self-contained HTML: side-by-side exact | cached | reference, error maps, speed-vs-error."""
    best = {m: min((e for e in entries if e["mode"] == m), key=lambda e: e["rel_mse"], default=None)
            for m in ("exact", "cached")}
    errs = {m: np.mean((e["_img"] - ref) ** 2 / (ref**2 + 1e-2), axis=2) for m, e in best.items() if e}
    vmax = max((np.percentile(v, 99) for v in errs.values()), default=1.0)
    cells, heat = [], []
    for m in ("exact", "cached"):
        e = best[m]
        if e is None:
            continue
        label = f"{m}: {e['seconds']:.1f} s, relMSE {e['rel_mse']:.4f}"
        cells.append(f'<figure><img src="data:image/png;base64,{_png_b64(to_srgb8(e["_img"]))}">'
                     f"<figcaption>{html.escape(label)}</figcaption></figure>")
        heat.append(f'<figure><img src="data:image/png;base64,{_png_b64(_heat(errs[m], vmax))}">'
                    f"<figcaption>{m} relative squared error (0 to {vmax:.3g})</figcaption></figure>")
    cells.append(f'<figure><img src="data:image/png;base64,{_png_b64(to_srgb8(ref))}">'
                 f"<figcaption>reference</figcaption></figure>")
    def ratio(e):
        r = e.get("ratio_to_exact")
        return "" if r is None else f"{r:.3f}"

    rows = "".join(
        f"<tr><td>{e['mode']}</td><td>{e.get('inner_samples', '')}</td><td>{e.get('spp', '')}</td>"
        f"<td>{e.get('iterations', '')}</td><td>{e['seconds']:.2f}</td><td>{e['rel_mse']:.5f}</td>"
        f"<td>{ratio(e)}</td></tr>" for e in entries)

    def when(t):
        return f"{t:.2f} s" if t is not None else "not reached in the measured range"

    cross_txt = when(report["crossover_seconds"]) + "; its error is a quarter of exact's from " + when(
        report.get("quarter_error_seconds"))
    by = report.get("by_exact_setting", {})
    if len(by) > 1:
        cross_txt += " (against the best exact curve at each time). Against one exact setting: " + "; ".join(
            f"N = {k}: wins from {when(v['crossover_seconds'])}, a quarter from {when(v['quarter_error_seconds'])}"
            for k, v in by.items())
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>nlnrc-style compare</title>
<style>body{{font-family:sans-serif;margin:1.5em}} figure{{display:inline-block;margin:0 1em 1em 0}}
img{{image-rendering:pixelated;width:320px}} td,th{{padding:0 1em;text-align:right}}</style></head><body>
<h1>Exact vs cached: {html.escape(os.path.basename(report['config']))}</h1>
<p>{report['width']}x{report['height']}; reference {html.escape(str(report['reference']))}.
Cached wins from {cross_txt}.</p>
<h2>Best of each</h2>{''.join(cells)}
<h2>Error maps</h2>{''.join(heat)}
<h2>Speed against error</h2><img style="width:550px" src="data:image/png;base64,{_plot(entries)}">
<h2>All runs</h2><table><tr><th>mode</th><th>inner samples</th><th>spp</th><th>iterations</th><th>seconds</th>
<th>relMSE</th><th>cached / exact at equal time</th></tr>
{rows}</table></body></html>
"""
