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
import json
import os
import time

import numpy as np

from nlnrc_style.integrators import PathTreeIntegrator, RenderStats
from nlnrc_style.outputs import MISS_ID, read_exr, to_srgb8, write_exr, write_json, write_png, write_text

from .cached import cached_integrator
from .diagnostics import EDGE_AMPLIFICATION, LUM, i_diagnosis, inner_maps, regions, rel_sq, summary
from .session import Session
from .trainer import Trainer


def rel_mse(img: np.ndarray, ref: np.ndarray) -> float:
    """mean((img - ref)^2 / (ref^2 + 0.01)) over pixels and channels."""
    return float(rel_sq(img, ref).mean())


#: An entry's relMSE off the emitters less the reference's own (when a list of references
#: gives an estimate of it, :func:`read_references`).
NET = "rel_mse_off_emitters_net"

#: Pixels this close (in pixels) to one whose first hit is an emitter are left out of the error
#: off the emitters (:func:`rel_mse_off`).
EMITTER_MARGIN = 2


def emitter_margin_mask(shape_id: np.ndarray, shape_emitter: np.ndarray, margin: int = EMITTER_MARGIN) -> np.ndarray:
    """(H, W) bool: pixels within ``margin`` pixels (Chebyshev distance) of a pixel whose
    reference sample 0 hit an emitting shape (``shape_id`` (H, W), -1 for a miss;
    ``shape_emitter`` (n_shapes,), -1 for none)."""
    em = np.zeros(shape_id.shape, bool)
    hit = shape_id >= 0
    em[hit] = shape_emitter[shape_id[hit]] >= 0
    out = em.copy()
    H, W = em.shape
    for dy in range(-margin, margin + 1):
        for dx in range(-margin, margin + 1):
            ys, yd = slice(max(0, -dy), H - max(0, dy)), slice(max(0, dy), H - max(0, -dy))
            xs, xd = slice(max(0, -dx), W - max(0, dx)), slice(max(0, dx), W - max(0, -dx))
            out[yd, xd] |= em[ys, xs]
    return out


def rel_mse_off(img: np.ndarray, ref: np.ndarray, drop: np.ndarray) -> float:
    """relMSE over the pixels not in ``drop`` (:func:`emitter_margin_mask`). At a bright
    emitter's silhouette the error is the pixel's coverage by the emitter, the same for every
    estimator (the emitter's radiance is exact on both sides): a few such pixels, where a sample
    hits the light that the reference's samples missed, held more than half of a Cornell box's
    relMSE and swung it 2x between seeds."""
    e = rel_sq(img, ref)
    keep = ~drop
    return float(e[keep].mean()) if keep.any() else float(e.mean())


def _render(integrator, spp, seed):
    st = RenderStats()
    integrator.warm_up()
    t0 = time.perf_counter()
    film = integrator.render(spp, seed, stats=st)
    return film.images(), time.perf_counter() - t0, st


def exact_curves(session: Session) -> list:
    """The inner-sample settings of the compare's exact curves (``compare.exact_inner_samples``,
    else the run's own)."""
    return session.side.compare.exact_inner_samples or [session.cfg.exact.inner_samples]


def exact_budgets(session: Session) -> list[tuple[list[int], int]]:
    """The exact renders a compare makes: (inner samples, spp) for each setting and budget."""
    return [(list(ns), spp) for ns in exact_curves(session) for spp in session.side.compare.exact_spp]


def exact_budget(session: Session, ns: list[int], spp: int) -> tuple[dict, dict]:
    """One exact render of the compare, inner samples ``ns`` at ``spp``: (entry without its
    errors, images)."""
    ex = session.cfg.exact.model_copy(update={"inner_samples": ns})
    tag = "" if len(exact_curves(session)) == 1 else "N" + "-".join(map(str, ns)) + "-"
    imgs, t, st = _render(PathTreeIntegrator(session.scene, session.tracer, session.styleset, ex), spp, session.seed)
    return {"mode": "exact", "spp": spp, "inner_samples": list(ns), "seconds": t,
            "rays": int(sum(st.rays.values())), "image": f"exact-{tag}{spp}spp.png"}, imgs


def cached_chain(session: Session, run_dir: str, progress: bool = True, log=print) -> list[tuple[dict, dict]]:
    """Train the cache through the compare's budgets (``compare.train_iterations``, one chain:
    each budget continues the last) and render after each: [(entry without its errors,
    images)]. The checkpoint and loss curve go to ``run_dir``."""
    side, cfg, cmp = session.side, session.cfg, session.side.compare
    trainer = Trainer(session, run_dir)
    out = []
    for it in sorted(cmp.train_iterations):
        trainer.run(it, progress=progress, log=log)
        ci = cached_integrator(session, trainer.cache)
        imgs, t, st = _render(ci, cmp.cached_spp, session.seed)
        out.append(({"mode": "cached", "iterations": it, "spp": cmp.cached_spp, "gather": side.cached.gather,
                     "gather_glossy": side.cached.gather_glossy,
                     # Styled smooth chain vertices (glass, mirrors) run the exact side's estimator over these.
                     "smooth_inner_samples": list(cfg.exact.inner_samples),
                     "train_seconds": trainer.train_seconds, "render_seconds": t,
                     "seconds": trainer.train_seconds + t, "rays": int(sum(st.rays.values())),
                     "image": f"cached-{it}it.png"}, imgs))
    trainer.save()
    return out


def run_compare(session: Session, run_dir: str, progress: bool = True, log=print, ray_opts=None) -> dict:
    """Reference, exact and cached renders of ``session``'s run into ``run_dir``; returns the report.
    The styles' prepasses run once (if they have not yet) and every render shares their results.

    ``ray_opts`` ``(workers, address)``: the reference, each exact budget and the cached chain
    run as Ray tasks (:mod:`.compare_tasks`), each budget on one CPU."""
    sc, side = session.scene, session.side
    session.run.run_prepass()
    cmp = side.compare
    entries = []
    # Reference.
    key = reference_key(session)
    if cmp.reference_exr:
        ref, ref_imgs, ref_info = read_references(cmp.reference_exr, session, key)
    os.makedirs(run_dir, exist_ok=True)
    if not cmp.reference_exr:
        path = render_reference(session, run_dir, log, ray_opts)
        ref, ref_imgs, ref_info = read_reference(path, session, key)
        del ref_info["exr"]
    if cmp.reference_control and "members" in ref_info and not all("control" in m for m in ref_info["members"]):
        from nlnrc_style.errors import ConfigError

        raise ConfigError("with compare.reference_control on, a list of references must be controlled ones "
                          "(the reference-controlled.exr of compare --reference-only)", "compare.reference_exr",
                          session.path)
    if cmp.reference_control and "control" not in ref_info and "members" not in ref_info:
        ref, ref_info = control_reference(session, run_dir, ref_imgs, ref_info, cmp.reference_exr or path, log)
        ref_imgs["rgb"] = ref
    write_png(os.path.join(run_dir, "reference.png"), ref)
    drop = reference_drop(ref_imgs, sc)
    ref_inner = inner_maps(ref_imgs)
    own = ref_info.get("own_rel_mse_off_emitters")  # with a list of references
    if own is not None:
        log(f"reference: the mean of {len(ref_info['members'])} ({ref_info['spp']} spp); its own relMSE, from "
            f"their spread, {ref_info['own_rel_mse']:.5f} (off the emitters {own:.5f})")

    def scored(e: dict, imgs: dict) -> None:
        """A measured render's errors against the reference, its PNG and its log line."""
        e["rel_mse"], e["rel_mse_off_emitters"] = rel_mse(imgs["rgb"], ref), rel_mse_off(imgs["rgb"], ref, drop)
        write_png(os.path.join(run_dir, e["image"]), imgs["rgb"])
        entries.append(e)
        e["_img"], e["_imgs"] = imgs["rgb"], imgs
        if e["mode"] == "exact":
            log(f"exact N={e['inner_samples']} {e['spp']:>4} spp: {e['seconds']:7.2f} s, relMSE {e['rel_mse']:.5f} "
                f"(off the emitters {e['rel_mse_off_emitters']:.5f})")
            return
        d = i_diagnosis(inner_maps(imgs), ref_inner, imgs["rgb"], ref)
        if d is not None:
            e["i_diagnosis"] = summary(d)
        log(f"cached {e['iterations']:>4} it: {e['seconds']:7.2f} s (training {e['train_seconds']:.2f} s), relMSE "
            f"{e['rel_mse']:.5f} (off the emitters {e['rel_mse_off_emitters']:.5f})")

    # Exact at several budgets, for each inner-sample setting (one curve each), and the cached
    # render after several training budgets: here, or as Ray tasks (training/compare_tasks.py).
    if ray_opts is not None:
        from .compare_tasks import budgets_on_ray

        for e, imgs in budgets_on_ray(session, run_dir, ray_opts, log):
            scored(e, imgs)
    else:
        for ns, spp in exact_budgets(session):
            scored(*exact_budget(session, ns, spp))
        for e, imgs in cached_chain(session, run_dir, progress, log):
            scored(e, imgs)
    # With the reference's own error known, each error less it: what it would be against the
    # exact image. Judged only while every exact error exceeds it (the curves are log-log).
    if own is not None:
        for e in entries:
            e[NET] = e["rel_mse_off_emitters"] - own
    net_ok = own is not None and all(e[NET] > 0.0 for e in entries if e["mode"] == "exact")
    for e in entries:
        if e["mode"] == "cached":
            per = {str(list(ns)): exact_at(entries, e["seconds"], ns) for ns in exact_settings(entries)}
            # The best curve at that time (what exact_at without ``only`` gives).
            ex = min((v for v in per.values() if v is not None), default=None)
            e["exact_rel_mse_at_equal_time"] = ex
            e["ratio_to_exact"] = None if ex is None else e["rel_mse"] / ex
            e["ratio_by_exact_setting"] = {k: None if v is None else e["rel_mse"] / v for k, v in per.items()}
            ext = exact_at(entries, e["seconds"], metric="rel_mse_off_emitters")
            e["ratio_to_exact_off_emitters"] = None if ext is None else e["rel_mse_off_emitters"] / ext
            exn = exact_at(entries, e["seconds"], metric=NET) if net_ok else None
            if exn is not None:
                e["ratio_to_exact_off_emitters_net"] = e[NET] / exn
            if ex is not None:
                net = e.get("ratio_to_exact_off_emitters_net")
                log(f"cached {e['iterations']:>4} it at {e['seconds']:.1f} s: "
                    f"{e['ratio_to_exact']:.3f} x exact's error at equal time "
                    f"(off the emitters: {e['ratio_to_exact_off_emitters']:.3f}"
                    + ("" if net is None else f"; both less the reference's own error: {net:.3f}") + ")")
    diag = diagnose(session, entries, ref_imgs, ref, drop)
    prepass = session.run.prepass_seconds
    report = {"config": session.path, "scene_hash": session.scene_hash, "width": sc.width, "height": sc.height,
              **({} if prepass is None else {"timings_s": {"prepass": prepass}}), "reference": ref_info,
              "entries": [{k: v for k, v in e.items() if not k.startswith("_")} for e in entries],
              "diagnosis": {k: v for k, v in diag.items() if not k.startswith("_")},
              "conventions": conventions(session),
              **verdict_times(entries),
              "off_emitters": {"margin_px": EMITTER_MARGIN, "pixels_left_out": int(drop.sum()),
                               **verdict_times(entries, "rel_mse_off_emitters")},
              **({"off_emitters_net": verdict_times(entries, NET)} if net_ok else {})}
    write_json(os.path.join(run_dir, "report.json"), report)
    write_text(os.path.join(run_dir, "report.html"), html_report(report, entries, ref, diag))
    return report


def best_entries(entries: list[dict]) -> dict:
    """The lowest-relMSE entry of each mode (``exact``, ``cached``; None where there is none)."""
    return {m: min((e for e in entries if e["mode"] == m), key=lambda e: e["rel_mse"], default=None)
            for m in ("exact", "cached")}


def diagnose(session: Session, entries: list[dict], ref_imgs: dict, ref: np.ndarray,
             drop: np.ndarray | None = None) -> dict:
    """Where the best cached render's error comes from (:mod:`.diagnostics`): its I against the
    reference's (bias, variance and amplification maps, kept under ``_maps`` for the page), the
    best exact render's I likewise, and the errors of both per region (shape at the first hit;
    the pixels ``drop`` beside a seen emitter apart)."""
    sc = session.scene
    best = best_entries(entries)
    ref_inner = inner_maps(ref_imgs)
    out: dict = {"_maps": {}}
    for m, e in best.items():
        if e is None:
            continue
        d = i_diagnosis(inner_maps(e["_imgs"]), ref_inner, e["_img"], ref)
        out[m] = {"entry": e["image"], **({} if d is None else summary(d))}
        out["_maps"][m] = d
    if "shape_id" in ref_imgs:
        mt = sc.materials
        kinds = [mt.kinds[mt.mat_kind[s.material]].name for s in sc.shapes]
        rough = [float(sc.mat_roughness[s.material]) for s in sc.shapes]
        errs = {m: rel_sq(e["_img"], ref) for m, e in best.items() if e}
        out["regions"] = regions(np.asarray(ref_imgs["shape_id"]), [s.name for s in sc.shapes], kinds, rough, errs,
                                 out["_maps"].get("cached"), drop,
                                 f"within {EMITTER_MARGIN} px of a seen emitter")
    return out


def reference_exact(session: Session):
    """The exact settings of the compare's reference (``compare.reference_inner_samples``, else
    4x the run's inner samples)."""
    cfg, cmp = session.cfg, session.side.compare
    return cfg.exact.model_copy(update={"inner_samples": cmp.reference_inner_samples or
                                        [4 * n for n in cfg.exact.inner_samples]})


#: The reference's seed is the run's plus this (independent of the renders it is compared with).
REFERENCE_SEED_OFFSET = 1000


def render_reference(session: Session, run_dir: str, log=print, ray_opts=None) -> str:
    """Render the exact reference of ``session``'s compare (``compare.reference_spp`` and
    ``reference_inner_samples``) into ``run_dir/reference.exr``, with what it was rendered from
    in its header (:func:`read_reference` checks it); returns the path. With ``ray_opts``
    ``(workers, address)`` it renders as Ray tasks of whole pixels (the same image)."""
    cmp = session.side.compare
    session.run.run_prepass()
    ex = reference_exact(session)
    log(f"reference: exact, {cmp.reference_spp} spp, inner samples {ex.inner_samples}"
        + ("" if ray_opts is None else " (Ray tasks)"))
    if ray_opts is None:
        it = PathTreeIntegrator(session.scene, session.tracer, session.styleset, ex)
        imgs, t, _ = _render(it, cmp.reference_spp, session.seed + REFERENCE_SEED_OFFSET)
    else:
        from .compare_tasks import reference_on_ray

        imgs, t = reference_on_ray(session, ex, ray_opts, log=log)
    os.makedirs(run_dir, exist_ok=True)
    path = os.path.join(run_dir, "reference.exr")
    write_exr(path, imgs, {"reference_key": reference_key(session), "reference_spp": cmp.reference_spp,
                           "reference_inner_samples": json.dumps(ex.inner_samples), "reference_seconds": float(t),
                           "reference_seed": session.seed + REFERENCE_SEED_OFFSET})
    return path


def reference_only(session: Session, run_dir: str, log=print, ray_opts=None) -> str:
    """``compare --reference-only``: the reference (:func:`render_reference`) and, with
    ``compare.reference_control``, its controlled version; returns the file to reuse."""
    path = render_reference(session, run_dir, log, ray_opts)
    if not session.side.compare.reference_control:
        return path
    _, ref_imgs, ref_info = read_reference(path, session, reference_key(session))
    return control_reference(session, run_dir, ref_imgs, ref_info, path, log)[1]["controlled_exr"]


def control_reference(session: Session, run_dir: str, ref_imgs: dict, ref_info: dict, src: str, log=print
                      ) -> tuple[np.ndarray, dict]:
    """The reference with its pixel noise taken out (:mod:`.reference_control`), written as
    ``run_dir/reference-controlled.exr`` (from the reference EXR ``src``); (rgb, ref_info with
    ``control``). Refuses a reference without the header that says how it was rendered."""
    from nlnrc_style.errors import ConfigError

    from .reference_control import controlled_reference, write_controlled

    if "spp" not in ref_info:
        raise ConfigError(f"reference image {src} has no reference_spp / seed header (not written by compare): "
                          "its camera samples cannot be repeated for compare.reference_control",
                          "compare.reference_control", session.path)
    rgb, ctl = controlled_reference(session, ref_imgs, ref_info["spp"], ref_info["seed"], log)
    out = os.path.join(run_dir, "reference-controlled.exr")
    write_controlled(src, out, rgb, {"reference_controlled": json.dumps(ctl), "reference_seed": ref_info["seed"]})
    log(f"wrote {out}; reuse it with --set compare.reference_exr={out}")
    return rgb, {**ref_info, "control": ctl, "controlled_exr": out}


def reference_key(session: Session) -> str:
    """What a reference image depends on: the scene as rendered (camera and film included), the
    styles, the bindings and the exact estimator's settings other than its sample counts."""
    from nlnrc_style.render import config_hash

    cfg = session.cfg
    return config_hash({"scene": session.run.scene_dict, "styles": cfg.styles,
                        "bindings": [b.model_dump() for b in cfg.bindings], "global_style": cfg.global_style,
                        "exact": cfg.exact.model_dump(exclude={"inner_samples"})})


def read_reference(path: str, session: Session, key: str) -> tuple[np.ndarray, dict, dict]:
    """The reference EXR ``path`` (a ``reference.exr`` of an earlier compare, or any image of
    the scene's size): (rgb, images with its I channels and shape ids, info for the report).
    Refuses, in one line, an image of another size or one that an earlier compare rendered from
    another scene, camera, styles or estimator."""
    from nlnrc_style.errors import ConfigError

    sc = session.scene
    if not os.path.isfile(path):
        raise ConfigError(f"reference image {path} not found", "compare.reference_exr", session.path)
    try:
        ch, header = read_exr(path)
        ref = np.stack([ch["R"], ch["G"], ch["B"]], axis=-1).astype(np.float32)
    except Exception as e:  # not an EXR, or no RGB layer
        raise ConfigError(f"cannot read reference image {path}: {str(e).strip() or type(e).__name__}",
                          "compare.reference_exr", session.path) from None
    if ref.shape[:2] != (sc.height, sc.width):
        raise ConfigError(f"reference is {ref.shape[1]}x{ref.shape[0]}, render is {sc.width}x{sc.height}",
                          "compare.reference_exr", session.path)
    saved = header.get("reference_key")
    if saved is not None and str(saved) != key:
        raise ConfigError(f"reference image {path} was rendered from another scene, camera, styles or estimator "
                          "than this config's (render it again: leave compare.reference_exr unset)",
                          "compare.reference_exr", session.path)
    imgs = {"rgb": ref, **{k: v for k, v in ch.items() if k.startswith("inner_I_")}}
    if "shape_id" in ch:
        sid = ch["shape_id"].astype(np.int64)
        imgs["shape_id"] = np.where(sid == MISS_ID, -1, sid)
    if "Z" in ch:
        imgs["depth"] = ch["Z"]
    info = {"exr": path}
    if saved is not None:
        info.update(spp=int(header["reference_spp"]), inner_samples=json.loads(str(header["reference_inner_samples"])),
                    seconds=float(header["reference_seconds"]))
        # References written before the seed went into the header were all rendered with this one.
        info["seed"] = int(header.get("reference_seed", session.seed + REFERENCE_SEED_OFFSET))
        if "reference_controlled" in header:
            info["control"] = json.loads(str(header["reference_controlled"]))
    return ref, imgs, info


def read_references(src: str | list[str], session: Session, key: str) -> tuple[np.ndarray, dict, dict]:
    """``compare.reference_exr``: one reference EXR (:func:`read_reference`), or a list of
    references of this config rendered with different seeds, averaged with weights their spp.
    The average of K independent references has 1/K of one's noise; their spread estimates
    what is left, in ``info["own_rel_mse"]`` (and ``own_rel_mse_off_emitters``): the relMSE
    the reference itself has against the exact image, which every error measured against it
    includes (:func:`reference_own_error`; off the emitters as :func:`reference_drop`). Refuses,
    in one line, members without the spp and seed header of a compare reference, and two of
    the same seed (the same samples)."""
    from nlnrc_style.errors import ConfigError

    if isinstance(src, str) or len(src) == 1:
        return read_reference(src if isinstance(src, str) else src[0], session, key)
    members = [read_reference(p, session, key) for p in src]
    seeds = {}
    for p, (_, _, info) in zip(src, members, strict=True):
        if "spp" not in info:
            raise ConfigError(f"{p} has no reference_spp / seed header (not written by compare): a list of "
                              "references must be compare's, to be averaged", "compare.reference_exr", session.path)
        if info["seed"] in seeds:
            raise ConfigError(f"{seeds[info['seed']]} and {p} were rendered with the same seed {info['seed']} "
                              "(the same samples, not independent): render one with --set render.seed=...",
                              "compare.reference_exr", session.path)
        seeds[info["seed"]] = p
    spp = np.array([info["spp"] for _, _, info in members], np.float64)
    w = spp / spp.sum()
    rgbs = np.stack([m[0].astype(np.float64) for m in members])
    ref = np.tensordot(w, rgbs, axes=1)
    imgs = dict(members[0][1])  # shape ids and depth of the first member (its sample 0)
    imgs["rgb"] = ref.astype(np.float32)
    for k in members[0][1]:
        if k.startswith("inner_I_") and all(k in m[1] for m in members):
            imgs[k] = np.tensordot(w, np.stack([np.asarray(m[1][k], np.float64) for m in members]), axes=1)
    info = {"exr": list(src), "spp": int(spp.sum()), "inner_samples": members[0][2].get("inner_samples"),
            "seconds": float(sum(m[2].get("seconds", 0.0) for m in members)), "seed": [m[2]["seed"] for m in members],
            "members": [m[2] for m in members]}
    info["own_rel_mse"], info["own_rel_mse_off_emitters"] = reference_own_error(
        reference_variance(rgbs, w), imgs["rgb"], reference_drop(imgs, session.scene))
    return imgs["rgb"], imgs, info


def reference_drop(ref_imgs: dict, scene) -> np.ndarray:
    """(H, W) bool: the pixels the errors off the emitters leave out (:func:`emitter_margin_mask`
    of the reference's shape ids; none without them)."""
    if "shape_id" not in ref_imgs:
        return np.zeros(np.shape(ref_imgs["rgb"])[:2], bool)
    return emitter_margin_mask(np.asarray(ref_imgs["shape_id"]), scene.shape_emitter)


def reference_variance(rgbs: np.ndarray, w: np.ndarray) -> np.ndarray:
    """(H, W, 3) unbiased estimate of the variance of the weighted mean m = sum_k w_k x_k of K
    >= 2 independent estimates ``rgbs`` (K, H, W, 3) whose variances are inversely proportional
    to their weights ``w`` (K,) (their spp, normalised to sum 1): sum_k w_k (x_k - m)^2 / (K - 1)
    (with Var x_k = s / w_k, its expectation is (K - 1) s, and Var m = s)."""
    mean = np.tensordot(w, rgbs, axes=1)
    return np.tensordot(w, (rgbs - mean) ** 2, axes=1) / (len(w) - 1)


def reference_own_error(var: np.ndarray, ref: np.ndarray, drop: np.ndarray) -> tuple[float, float]:
    """The reference's own relMSE (all pixels, off the emitters ``drop``) from its variance map
    (:func:`reference_variance`), in :func:`rel_mse`'s weights: what the relMSE of an estimate
    independent of the reference exceeds its relMSE against the exact image by, in
    expectation."""
    e = (var / (ref.astype(np.float64) ** 2 + 0.01)).mean(axis=-1)
    keep = ~drop
    return float(e.mean()), float(e[keep].mean()) if keep.any() else float(e.mean())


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
        "rough_first_vertex": (("g(Le + mean of {} lattice light samples + cache(v)), the cache learning what light "
                                "sampling leaves".format(side.cached.direct_samples) if side.cache.split_direct
                                else "g(cache(v))") if side.cached.gather == 0 else
                               f"g(mean of {side.cached.gather} one-bounce samples with the cache behind them)")
                              + ("" if side.cached.gather_glossy <= side.cached.gather else
                                 f"; at glossy ones g(mean of {side.cached.gather_glossy} one-bounce samples)")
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


def verdict_times(entries: list[dict], metric: str = "rel_mse") -> dict:
    """When cached wins and when its error is a quarter of exact's, by ``metric``: against the
    best exact curve and against each exact setting."""
    return {"crossover_seconds": crossover(entries, 1.0, None, metric),
            "quarter_error_seconds": crossover(entries, 0.25, None, metric),
            "by_exact_setting": {str(list(ns)): {"crossover_seconds": crossover(entries, 1.0, ns, metric),
                                                 "quarter_error_seconds": crossover(entries, 0.25, ns, metric)}
                                 for ns in exact_settings(entries)}}


def exact_at(entries: list[dict], t: float, only: tuple | None = None, metric: str = "rel_mse") -> float | None:
    """The exact renders' relMSE at wall time t: each inner-sample setting's curve interpolated
    log-log, the lowest of them (or the curve of setting ``only``). None when no exact render was
    that fast.

    Past its last point a curve is extended with the log-log slope from the last point back to
    the latest one that took at most half as long, and never upward. Two renders with almost the
    same time give a slope that is all timing noise. Without such a point the curve is extended
    flat."""
    best = None
    for ns in exact_settings(entries) if only is None else [tuple(only)]:
        pts = sorted((e["seconds"], e[metric]) for e in entries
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


def crossover(entries: list[dict], factor: float = 1.0, only: tuple | None = None,
              metric: str = "rel_mse") -> float | None:
    """The first cached budget (seconds) whose error is below ``factor`` x the exact error at equal
    time (:func:`exact_at`, best curve or the curve ``only``); None if none is in the measured range."""
    for e in sorted((e for e in entries if e["mode"] == "cached"), key=lambda e: e["seconds"]):
        ex = exact_at(entries, e["seconds"], only, metric)
        if ex is not None and e[metric] < factor * ex:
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


def _signed(x: np.ndarray, vmax: float) -> np.ndarray:
    """Signed values -> RGB8: blue below 0, red above, white at 0, saturated at +-vmax."""
    import matplotlib

    cmap = matplotlib.colormaps["RdBu_r"]
    return (cmap(np.clip(0.5 + 0.5 * x / max(vmax, 1e-12), 0, 1))[..., :3] * 255).astype(np.uint8)


def _figure(img8: np.ndarray, caption: str) -> str:
    return (f'<figure><img src="data:image/png;base64,{_png_b64(img8)}" alt="{html.escape(caption)}">'
            f"<figcaption>{html.escape(caption)}</figcaption></figure>")


def _fmt(x, f: str) -> str:
    """``x`` formatted with ``f``, or an empty string for None."""
    return "" if x is None else format(x, f)


def _when(t) -> str:
    return f"{t:.1f} s" if t is not None else "not in the measured range"


def reference_text(ref: dict) -> str:
    """One sentence on the reference, for a reader."""
    if "members" in ref:
        return (f"the reference is the mean of {len(ref['members'])} references with seeds {ref['seed']} "
                f"({ref['spp']} spp in all, N_d = {ref['inner_samples']}; {ref['seconds']:.0f} s): "
                + "; ".join(reference_text({**m, "exr": p}) for p, m in zip(ref["exr"], ref["members"], strict=True))
                + f". Its own relMSE, estimated from their spread, is {ref['own_rel_mse']:.5f} "
                f"({ref['own_rel_mse_off_emitters']:.5f} off the emitters), included in every error below")
    if "exr" in ref and "spp" in ref:
        out = (f"the reference is {ref['exr']}, an exact render with {ref['spp']} spp and N_d = "
               f"{ref['inner_samples']} inner samples ({ref['seconds']:.0f} s)")
    elif "exr" in ref:
        return f"the reference is the image {ref['exr']}"
    else:
        out = (f"the reference is an exact render with {ref['spp']} spp and N_d = {ref['inner_samples']} inner "
               f"samples ({ref['seconds']:.0f} s)")
    c = ref.get("control")
    if c:
        out += (f", its pixel noise taken out by a control variate (a cache of {c['iterations']} iterations "
                f"rendered at its camera samples and at {c['spp']} spp; {c['seconds']:.0f} s; the raw "
                f"reference's relMSE against the result {c['rel_mse_raw_to_controlled']:.5f})")
    return out


def verdicts(report: dict, entries: list[dict]) -> list[dict]:
    """Rows of the summary table, for relMSE and then for relMSE off the emitters: against the best
    exact curve at each time, then against each exact setting: when the cached render wins,
    when its error is a quarter of exact's, and its lowest error ratio (with the budget where it
    was reached)."""
    out = []
    metrics = (("rel_mse", "relMSE", report),
               ("rel_mse_off_emitters", "relMSE off the emitters' edges", report.get("off_emitters")),
               (NET, "relMSE off the emitters' edges, less the reference's own", report.get("off_emitters_net")))
    for metric, label, times in metrics:
        if times is None or not all(metric in e for e in entries):
            continue
        rows = [("best exact curve at each time", times["crossover_seconds"], times["quarter_error_seconds"], None)]
        for k, v in times.get("by_exact_setting", {}).items():
            rows.append((f"exact, N_d = {k}", v["crossover_seconds"], v["quarter_error_seconds"], tuple(eval_list(k))))
        for against, win, quarter, only in rows:
            best = None
            for e in entries:
                ex = exact_at(entries, e["seconds"], only, metric) if e["mode"] == "cached" else None
                if ex is not None and (best is None or e[metric] / ex < best[0]):
                    best = (e[metric] / ex, e["seconds"])
            r, at = best if best is not None else (None, None)
            out.append({"metric": label, "against": against, "wins_from": win, "quarter_from": quarter,
                        "best_ratio": r, "best_ratio_at": at})
    return out


def eval_list(text: str) -> list[int]:
    """The inner-sample setting of a report key such as ``"[16, 4]"``."""
    return [int(x) for x in text.strip("[]").split(",") if x.strip()]


def _diagnosis_html(diag: dict | None) -> str:
    """The section on where the cached error comes from: maps, summary numbers, regions."""
    if not diag or not diag.get("_maps", {}).get("cached"):
        return ("<h2>Where the cached error comes from</h2><p>No I channels in the renders (no rough styled "
                "vertex at the first hit, or a reference image without them): nothing to diagnose.</p>")
    maps = diag["_maps"]
    c = maps["cached"]
    rel_bias = np.where(c["mask"], (c["bias"] @ LUM), 0.0)
    bmax = float(np.percentile(np.abs(rel_bias[c["mask"]]), 99)) if c["mask"].any() else 1.0
    imax = max(float(np.percentile(d["i_err"][d["mask"]], 99)) for d in maps.values() if d is not None)
    vmax = max(float(np.percentile(d["variance"][d["mask"]], 99)) for d in maps.values() if d is not None)
    figs = [_figure(_signed(rel_bias, bmax), f"cached I bias, luminance (red: too bright; +-{bmax:.3g})"),
            _figure(_heat(c["variance"], vmax), f"cached I variance over the pixel's samples (0 to {vmax:.3g})"),
            _figure(_heat(c["i_err"], imax), f"cached I relative squared error (0 to {imax:.3g})"),
            _figure(_heat(np.minimum(c["amplification"], 30.0), 30.0),
                    "amplification: styled error / I error (0 to 30)")]
    if maps.get("exact") is not None:
        e = maps["exact"]
        figs.append(_figure(_heat(e["i_err"], imax), f"best exact render's I relative squared error (0 to {imax:.3g})"))
        figs.append(_figure(_heat(e["variance"], vmax), f"best exact render's I variance (0 to {vmax:.3g})"))

    def num(x, f=".4g"):
        return "" if x is None else format(x, f)

    summ = "".join(
        f"<tr><td>{m}</td><td>{num(d.get('styled_rel_mse'))}</td><td>{num(d.get('i_rel_mse'))}</td>"
        f"<td>{num(d.get('i_mean_bias_lum'), '+.4g')}</td><td>{num(d.get('i_variance'))}</td>"
        f"<td>{num(d.get('edge_pixels'), '.1%')}</td><td>{num(d.get('edge_error_share'), '.1%')}</td></tr>"
        for m, d in ((m, diag.get(m)) for m in ("cached", "exact")) if d and "pixels" in d)
    reg = ""
    if diag.get("regions"):
        reg = "<h3>By region (shape at the first hit)</h3><table><tr><th>region</th><th>material</th><th>pixels</th>" \
              "<th>cached relMSE</th><th>share of cached error</th><th>exact relMSE</th><th>share of exact error</th>" \
              "<th>cached I relMSE</th><th>cached I bias</th></tr>" + "".join(
                  f"<tr><td>{html.escape(r['region'])}</td><td>{html.escape(r['material'])}</td><td>{r['pixels']}</td>"
                  f"<td>{num(r.get('cached_rel_mse'))}</td><td>{num(r.get('cached_share'), '.1%')}</td>"
                  f"<td>{num(r.get('exact_rel_mse'))}</td><td>{num(r.get('exact_share'), '.1%')}</td>"
                  f"<td>{num(r.get('cached_i_rel_mse'))}</td><td>{num(r.get('cached_i_bias_lum'), '+.4g')}</td></tr>"
                  for r in diag["regions"]) + "</table>"
    return f"""<h2>Where the cached error comes from</h2>
<p>The I that each style is applied to at the camera vertex, against the reference's I, on the pixels
whose samples all had one. Band edges are the pixels where the styled error is at least
{EDGE_AMPLIFICATION:g} times the I error.</p>
<div class="row">{''.join(figs)}</div>
<table><tr><th>best render</th><th>styled relMSE</th><th>I relMSE</th><th>mean I bias (luminance)</th>
<th>I variance</th><th>band-edge pixels</th><th>their share of the styled error</th></tr>{summ}</table>
{reg}"""


def html_report(report: dict, entries: list[dict], ref: np.ndarray, diag: dict | None = None) -> str:
    """Self-contained HTML: the verdicts, side-by-side exact | cached | reference, error maps,
    where the cached error comes from, speed against error, every run."""
    best = best_entries(entries)
    errs = {m: rel_sq(e["_img"], ref) for m, e in best.items() if e}
    vmax = max((np.percentile(v, 99) for v in errs.values()), default=1.0)
    cells, heat = [], []
    for m in ("exact", "cached"):
        e = best[m]
        if e is None:
            continue
        what = f"N_d = {e['inner_samples']}, {e['spp']} spp" if m == "exact" else f"{e['iterations']} iterations"
        label = f"best {m} ({what}): {e['seconds']:.1f} s, relMSE {e['rel_mse']:.4f}"
        cells.append(_figure(to_srgb8(e["_img"]), label))
        heat.append(_figure(_heat(errs[m], vmax), f"{m}: relative squared error (0 to {vmax:.3g})"))
    cells.append(_figure(to_srgb8(ref), "reference"))

    def ratio(e):
        r = e.get("ratio_to_exact")
        return "" if r is None else f"{r:.3f}"

    own = report["reference"].get("own_rel_mse_off_emitters")

    rows = "".join(
        f"<tr><td>{e['mode']}</td><td>{e.get('inner_samples', '')}</td><td>{e.get('spp', '')}</td>"
        f"<td>{e.get('iterations', '')}</td><td>{e['seconds']:.2f}</td><td>{e['rel_mse']:.5f}</td>"
        f"<td>{_fmt(e.get('rel_mse_off_emitters'), '.5f')}</td>"
        f"<td>{_fmt(e.get('i_diagnosis', {}).get('i_rel_mse'), '.5f')}</td>"
        f"<td>{ratio(e)}</td><td>{_fmt(e.get('ratio_to_exact_off_emitters'), '.3f')}</td>"
        f"{'' if own is None else '<td>' + _fmt(e.get('ratio_to_exact_off_emitters_net'), '.3f') + '</td>'}</tr>"
        for e in entries)
    vrows = "".join(
        f"<tr><td>{html.escape(v['metric'])}</td><td>{html.escape(v['against'])}</td>"
        f"<td>{_when(v['wins_from'])}</td><td>{_when(v['quarter_from'])}</td>"
        f"<td>{'' if v['best_ratio'] is None else format(v['best_ratio'], '.3f')}"
        f"{'' if v['best_ratio_at'] is None else ' at ' + format(v['best_ratio_at'], '.1f') + ' s'}</td></tr>"
        for v in verdicts(report, entries))
    return f"""<!doctype html><html><head><meta charset="utf-8"><title>nlnrc-style compare</title>
<style>body{{font-family:sans-serif;margin:1.5em;max-width:1400px}} figure{{display:inline-block;margin:0 1em 1em 0;
vertical-align:top;width:320px}} figcaption{{font-size:90%}} img{{image-rendering:pixelated;width:320px}}
table{{border-collapse:collapse;margin:0.5em 0 1em}} td,th{{padding:0.15em 0.8em;text-align:right;
border-bottom:1px solid #ddd}} th{{background:#f3f3f3}} td:first-child,th:first-child{{text-align:left}}
.row{{display:flex;flex-wrap:wrap}}</style></head><body>
<h1>Exact vs cached: {html.escape(os.path.basename(report['config']))}</h1>
<p>{report['width']}x{report['height']} pixels; {html.escape(reference_text(report['reference']))}. Errors are
relMSE against the reference, over all pixels and off the emitters' edges (without the pixels
within {EMITTER_MARGIN} px of a directly seen emitter, whose error is their coverage by the emitter, the
same for every estimator); cached times include all training so far.</p>
<table id="verdicts"><tr><th>error</th><th>cached against</th><th>cached wins from</th>
<th>its error is a quarter of exact's from</th><th>lowest cached / exact error at equal time</th></tr>{vrows}</table>
<h2>Best of each</h2><div class="row">{''.join(cells)}</div>
<h2>Error maps</h2><div class="row">{''.join(heat)}</div>
{_diagnosis_html(diag)}
<h2>Speed against error</h2><img style="width:550px" src="data:image/png;base64,{_plot(entries)}" alt="plot">
<h2>All runs</h2><table><tr><th>mode</th><th>inner samples</th><th>spp</th><th>iterations</th><th>seconds</th>
<th>relMSE</th><th>off the emitters</th><th>I relMSE</th><th>cached / exact at equal time</th>
<th>off the emitters</th>{'' if own is None else "<th>both less the reference's own error</th>"}</tr>
{rows}</table></body></html>
"""
