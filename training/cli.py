"""The ``nlnrc-style`` command line (a stable contract, see ARCHITECTURE.md).

``nlnrc-style render CONFIG [--mode exact|cached] [--checkpoint CKPT] [--spp N] [--seed S]
[--width W --height H] [--out FILE.exr] [--set key=value ...] [-D name=value ...]`` (``-D``: the
``$name`` parameters of a Mitsuba XML scene) [--workers N | --cluster ADDRESS]`` (Ray tasks; the
same image)

Exit status 0 on success, 2 on bad input (one line naming file, key and problem; traceback only
with ``--debug``), 130 when interrupted (the partial image is written; on Ray nothing is written
and the finished tasks are said), 1 when a Ray task or the cluster failed.
"""

from __future__ import annotations

import argparse
import re
import sys

import yaml

from nlnrc_style.errors import ConfigError, NlnrcError


def _parse_set(pairs: list[str]) -> dict:
    out = {}
    for p in pairs or []:
        if "=" not in p:
            raise ConfigError(f"expected key=value, got {p!r}", "--set")
        k, v = p.split("=", 1)
        if not k:
            raise ConfigError(f"empty key in {p!r}", "--set")
        try:
            out[k] = yaml.safe_load(v)
        except yaml.YAMLError:
            raise ConfigError(f"cannot parse value {v!r}", k, "--set") from None
    return out


def _parse_defines(items: list[str]) -> dict[str, str]:
    """``-D NAME=VALUE`` arguments as a dict (the values stay strings, as in Mitsuba)."""
    out = {}
    for p in items:
        k, sep, v = p.partition("=")
        if not sep or not k.strip():
            raise ConfigError(f"expected NAME=VALUE, got {p!r}", "-D")
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", k.strip()):
            raise ConfigError(f"{k.strip()!r} is not a parameter name (letters, digits, _)", "-D")
        out[k.strip()] = v
    return out


def _sweep_arg(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--sweep", action="append", default=[], metavar="KEY=V1,V2,...",
                   help=f"one {what} per value (the product of several --sweep keys), into one folder with a "
                        "sweep.json index; with --workers/--cluster each runs as Ray tasks")


def _cluster_args(p: argparse.ArgumentParser, what: str) -> None:
    p.add_argument("--workers", type=int, default=None, metavar="N", help=f"{what}; needs the 'cluster' extra")
    p.add_argument("--cluster", default=None, metavar="ADDRESS",
                   help="run the tasks on the Ray cluster at ADDRESS (also: RAY_ADDRESS) instead of a local Ray")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="nlnrc-style", description="Stylized physically based rendering.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene or run config")
    r.add_argument("config", help="a YAML/JSON file, a name in configs/ (of the working folder or the "
                                  "repository), or a built-in (cornell-box)")
    r.add_argument("--mode", choices=("exact", "cached"), default=None,
                   help="exact: the SRE path tree (a run config's default; a scene without styles renders "
                        "with the plain path tracer); cached: the neural radiance cache of --checkpoint")
    r.add_argument("--checkpoint", default=None, metavar="CKPT",
                   help="a cache checkpoint from 'nlnrc-style train' (runs/.../checkpoints/step-N.ckpt), "
                        "for --mode cached")
    r.add_argument("--spp", type=int, default=None, help="samples per pixel (overrides sampler.sample_count)")
    r.add_argument("--seed", type=int, default=None, help="random seed (default: the config's, else 0)")
    r.add_argument("--width", type=int, default=None)
    r.add_argument("--height", type=int, default=None)
    r.add_argument("--out", default=None, help="output EXR (default runs/<config>/<timestamp>/render.exr)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    r.add_argument("-D", action="append", default=[], dest="define", metavar="NAME=VALUE",
                   help="a $NAME parameter of a Mitsuba XML scene (wins over its <default>)")
    r.add_argument("--permissive", action="store_true",
                   help="a Mitsuba XML scene: replace unsupported plugins by the nearest supported one and drop "
                        "unknown parameters, each listed in the report's warnings")
    r.add_argument("--threads", type=int, default=None, help="tracing threads (default 2)")
    _cluster_args(r, "split the render into tasks of whole pixels on a local Ray of N CPUs (the image is "
                     "bit-identical to a one-process render)")
    _sweep_arg(r, "render")
    r.add_argument("--no-progress", action="store_true")
    r.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    for name, hlp in (("train", "train the neural radiance cache of a run config (NL-NRC)"),
                      ("compare", "exact vs cached: speed against error, report.json and report.html")):
        c = sub.add_parser(name, help=hlp)
        c.add_argument("config", help="a run config (or a scene): a file, a name in configs/, or a built-in")
        c.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
        c.add_argument("-D", action="append", default=[], dest="define", metavar="NAME=VALUE",
                       help="a $NAME parameter of a Mitsuba XML scene (wins over its <default>)")
        c.add_argument("--permissive", action="store_true",
                       help="a Mitsuba XML scene: replace what cannot be loaded, with warnings")
        c.add_argument("--width", type=int, default=None)
        c.add_argument("--height", type=int, default=None)
        c.add_argument("--out", default=None, help="run directory (default runs/<config>/<timestamp>)")
        c.add_argument("--no-progress", action="store_true")
        c.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
        if name == "train":
            c.add_argument("--resume", action="store_true", help="continue from the newest checkpoint in --out")
        else:
            _cluster_args(c, "run the reference (as tasks of whole pixels), each exact budget and the cached chain "
                             "as Ray tasks on a local Ray of N CPUs, each budget timed on one CPU")
            _sweep_arg(c, "compare")
            c.add_argument("--reference-only", action="store_true",
                           help="render only the reference (reference.exr in the run directory), to be reused by "
                                "later compares with --set compare.reference_exr=PATH")
    return ap


def _sweep_dir(config: str, out: str | None) -> str:
    """The folder of a sweep's outputs: ``--out DIR``, else a new ``runs/<config>/<timestamp>``
    (checked writable first; made only now, after every variant resolved)."""
    import os

    if out is not None and out.endswith(".exr"):
        raise ConfigError("a sweep writes one image per variant: give a folder, not an .exr file", "--out")
    _check_run_dir(config, out)
    d = _run_dir(config, out)
    os.makedirs(d, exist_ok=True)
    return d


def _sweep_index(folder: str, command: str, config: str, rows: list[dict], total: int, interrupted: bool) -> str:
    import os

    from nlnrc_style.outputs import write_json

    path = os.path.join(folder, "sweep.json")
    write_json(path, {"command": command, "config": os.path.abspath(config), "variants": rows,
                      "finished": len(rows), "total": total, "interrupted": interrupted})
    return path


def _render_sweep(args, opts, sets: dict, variants: list[dict]) -> int:
    """``render --sweep``: every variant resolved first, then rendered in turn (as Ray tasks with
    ``--workers``/``--cluster``) into one folder."""
    import dataclasses
    import os

    from nlnrc_style.cluster import ClusterInterrupted
    from nlnrc_style.render import render_config, resolve_render

    from .sweeps import slug

    if args.mode == "cached":
        raise ConfigError("a sweep renders exact or plain images (train a cache per variant instead)", "--sweep")
    runs = []
    for v in variants:
        o = dataclasses.replace(opts, overrides={**sets, **v}, out=None)
        runs.append((v, o, resolve_render(args.config, o)))
    folder = _sweep_dir(args.config, args.out)
    rows, stopped = [], False
    for k, (v, o, run) in enumerate(runs):
        name = slug(k, v)
        print(f"variant {k + 1} of {len(runs)}: {name}", file=sys.stderr)
        o = dataclasses.replace(o, out=os.path.join(folder, name + ".exr"))
        try:
            rep = render_config(run, o, log=lambda m: print(m, file=sys.stderr))
        except ClusterInterrupted as e:
            print(f"nlnrc-style: variant {name}: {e}", file=sys.stderr)
            stopped = True
            break
        rows.append({"variant": v, "name": name, "outputs": rep["outputs"], "seconds": rep["timings_s"]["render"],
                     "interrupted": rep["interrupted"]})
        if rep["interrupted"]:
            stopped = True
            break
    index = _sweep_index(folder, "render", args.config, rows, len(runs), stopped)
    print(f"wrote {len(rows)} of {len(runs)} variants in {folder}{os.sep} (index {index})")
    return 130 if stopped else 0


def _render(args) -> int:
    from nlnrc_style.render import RenderOptions, render_config, resolve_render

    from .sweeps import parse_sweeps

    sets = _parse_set(args.set)
    opts = RenderOptions(spp=args.spp, seed=args.seed, width=args.width, height=args.height, out=args.out,
                         overrides=sets, threads=args.threads, progress=not args.no_progress,
                         mode=args.mode, defines=_parse_defines(args.define), permissive=args.permissive,
                         workers=args.workers, cluster=args.cluster)
    if args.sweep:
        return _render_sweep(args, opts, sets, parse_sweeps(args.sweep, sets))
    if args.mode == "cached" and args.checkpoint is None:
        raise ConfigError("--mode cached needs --checkpoint CKPT (from nlnrc-style train)", "--checkpoint")
    if args.mode != "cached" and args.checkpoint is not None:
        raise ConfigError("--checkpoint goes with --mode cached", "--checkpoint")
    run = resolve_render(args.config, opts)  # once: the cached side renders the same scene and BVH
    hook = None
    if args.mode == "cached":
        from .cached import cached_hook
        from .session import open_session

        hook = cached_hook(open_session(run), args.checkpoint)
    rep = render_config(run, opts, log=lambda m: print(m, file=sys.stderr), integrator_hook=hook)
    o = rep["outputs"]
    print(f"wrote {o['exr']}, {o['png']}, {o['report']}")
    print(f"{rep['samples_done']} samples in {rep['timings_s']['render']:.2f} s "
          f"({rep['samples_per_s'] / 1e6:.3f} M samples/s, {rep['rays_per_s'] / 1e6:.2f} M rays/s), "
          f"NaNs caught: {rep['counters']['nan_caught']}")
    if rep["interrupted"]:
        print(f"interrupted: wrote the image so far ({rep['samples_done']} of {rep['samples_requested']} samples)",
              file=sys.stderr)
        return 130
    return 0


def tune_malloc() -> None:
    """Keep large buffers mapped between calls (glibc), as GLIBC_TUNABLES in the Makefile does.

    PLATFORM.md measured ~2x torch and ~10 % numpy throughput from this; a no-op off glibc."""
    import ctypes

    try:
        libc = ctypes.CDLL("libc.so.6")
        libc.mallopt(-3, 1 << 30)  # M_MMAP_THRESHOLD
        libc.mallopt(-1, 1 << 30)  # M_TRIM_THRESHOLD
    except (OSError, AttributeError):
        pass


def _check_run_dir(config: str, out: str | None) -> None:
    """The run directory can be written (before the work, not after it); nothing is made."""
    import os

    from nlnrc_style.outputs import check_writable

    if out:
        if os.path.exists(out) and not os.path.isdir(out):
            raise ConfigError("exists and is not a directory (the run directory)", "--out", out)
        check_writable(out, "--out")
    else:
        check_writable(os.path.join("runs", os.path.splitext(os.path.basename(config))[0]), None)


def _run_dir(config: str, out: str | None) -> str:
    """``--out``, else a new folder ``runs/<config>/<timestamp>`` (checked by :func:`_check_run_dir`)."""
    import os

    from nlnrc_style.outputs import new_run_dir

    if out:
        return out
    stem = os.path.splitext(os.path.basename(config))[0]
    return new_run_dir(os.path.join("runs", stem))  # exclusive: parallel runs get their own folders


def _train(args) -> int:
    import json
    import os

    from nlnrc_style.outputs import write_json, write_text
    from nlnrc_style.render import RenderOptions

    from .session import open_session
    from .trainer import Trainer

    if args.resume and not args.out:
        raise ConfigError("needs --out RUN_DIR, the run to continue", "--resume")
    s = open_session(args.config, RenderOptions(width=args.width, height=args.height, overrides=_parse_set(args.set),
                                                defines=_parse_defines(args.define), permissive=args.permissive),
                     "train")
    tr = Trainer(s, None)  # before the run folder is made: a bad setting found here leaves no folder
    _check_run_dir(args.config, args.out)
    if args.resume:
        tr.run_dir = args.out
        ck = tr.resume()
        if ck is None:
            raise ConfigError(f"no checkpoint to resume in {args.out}/checkpoints", "--resume")
        print(f"resumed from {ck} (iteration {tr.iteration})", file=sys.stderr)
        target = s.side.training.iterations
        if tr.iteration >= target:
            print(f"nothing to train: the run is at iteration {tr.iteration} and training.iterations is {target} "
                  f"(set training.iterations above {tr.iteration} to continue); nothing written", file=sys.stderr)
            return 0
    s.run.run_prepass()  # before a new run folder is made: a failing prepass leaves none
    run_dir = tr.run_dir = _run_dir(args.config, args.out)
    print(f"cache inputs: {tr.cache.spec.fields} (width {tr.cache.spec.width}); the plan:", file=sys.stderr)
    for item in s.plan:
        print(item.line(), file=sys.stderr)
    note = s.run.styleset.line_note()
    if note:
        print(note, file=sys.stderr)
    import yaml

    def finish():
        """Final checkpoint, loss curve, config.yaml and report.json in tr.run_dir, all or none."""
        from nlnrc_style.outputs import all_or_nothing

        with all_or_nothing():
            ck = tr.save()
            write_text(os.path.join(tr.run_dir, "config.yaml"),
                       yaml.safe_dump({**s.resolved["run"], "scene": s.resolved["scene"]}, sort_keys=False))
            last = tr.history[-1]
            prepass = {} if s.run.prepass_seconds is None else {"timings_s": {"prepass": s.run.prepass_seconds}}
            write_json(os.path.join(tr.run_dir, "report.json"), {
                "config": s.path, "scene_hash": s.scene_hash, "feature_spec": tr.cache.spec.to_dict(),
                "iterations": tr.iteration, "steps": tr.cache.step, "final_loss": last["loss"],
                "train_seconds": tr.train_seconds, **prepass, "checkpoint": ck, "history": tr.history})
        return ck, last

    from nlnrc_style.render import COMPILE_NOTICE, kernel_cache_is_cold

    if kernel_cache_is_cold():  # the first iteration compiles the sampler's kernels
        print(COMPILE_NOTICE, file=sys.stderr)
    try:
        try:
            tr.run(progress=not args.no_progress, log=lambda m: print(m, file=sys.stderr))
        except KeyboardInterrupt:
            return 130
        ck, last = finish()
    except OSError as e:  # a checkpoint or the report could not be written: keep the run so far elsewhere
        from nlnrc_style.outputs import OutputError, rescue_dir

        failed, why = e.filename or run_dir, e.strerror or str(e)
        tr.run_dir = rescue_dir()
        try:
            finish()
        except OSError as e2:
            raise OutputError(f"could not write {failed} ({why}), nor a copy in a temporary folder "
                              f"({e2.strerror or e2}): the run is lost") from None
        raise OutputError(f"could not write {failed} ({why}); the run so far (iteration {tr.iteration}) is in "
                          f"{tr.run_dir}{os.sep} instead (continue with --out {tr.run_dir} --resume)") from None
    print(f"wrote {ck}, {os.path.join(run_dir, 'loss.csv')}, {os.path.join(run_dir, 'loss.png')}, "
          f"{os.path.join(run_dir, 'report.json')}")
    print(json.dumps({"iterations": tr.iteration, "final_loss": round(last["loss"], 6),
                      "train_seconds": round(tr.train_seconds, 2)}))
    return 0


def _compare(args) -> int:
    import dataclasses
    import os

    from nlnrc_style.cluster import ClusterInterrupted
    from nlnrc_style.render import RenderOptions

    from .compare import read_references, reference_key, reference_only, run_compare
    from .session import open_session
    from .sweeps import parse_sweeps, slug

    ray_opts = None
    if args.workers is not None or args.cluster is not None:
        from nlnrc_style.cluster import check_ray_options

        check_ray_options(args.workers)
        ray_opts = (args.workers, args.cluster)
    sets = _parse_set(args.set)
    base = RenderOptions(width=args.width, height=args.height, overrides=sets, defines=_parse_defines(args.define),
                         permissive=args.permissive)
    variants = parse_sweeps(args.sweep, sets)
    sessions = []
    for v in variants:  # every variant resolved and checked before any work
        s = open_session(args.config, dataclasses.replace(base, overrides={**sets, **v}), "compare")
        s.run.run_prepass()  # before the run folder is made: a failing prepass leaves none
        if s.side.compare.reference_exr:  # likewise a reference image that does not fit
            read_references(s.side.compare.reference_exr, s, reference_key(s))
        sessions.append((v, s))
    log = lambda m: print(m, file=sys.stderr)  # noqa: E731
    if args.sweep:
        folder = _sweep_dir(args.config, args.out)
        rows, stopped = [], False
        for k, (v, s) in enumerate(sessions):
            name = slug(k, v)
            print(f"variant {k + 1} of {len(sessions)}: {name}", file=sys.stderr)
            run_dir = os.path.join(folder, name)
            try:
                if args.reference_only:
                    rows.append({"variant": v, "name": name, "reference": reference_only(s, run_dir, log, ray_opts)})
                    continue
                rep = run_compare(s, run_dir, progress=not args.no_progress, log=log, ray_opts=ray_opts)
            except (ClusterInterrupted, KeyboardInterrupt) as e:
                print(f"nlnrc-style: variant {name}: {e or 'interrupted'}", file=sys.stderr)
                stopped = True
                break
            rows.append({"variant": v, "name": name, "report": os.path.join(run_dir, "report.json"),
                         "crossover_seconds": rep["crossover_seconds"],
                         "quarter_error_seconds": rep["quarter_error_seconds"]})
        index = _sweep_index(folder, "compare", args.config, rows, len(sessions), stopped)
        print(f"wrote {len(rows)} of {len(sessions)} variants in {folder}{os.sep} (index {index})")
        return 130 if stopped else 0
    s = sessions[0][1]
    _check_run_dir(args.config, args.out)
    run_dir = _run_dir(args.config, args.out)
    if args.reference_only:
        path = reference_only(s, run_dir, log=log, ray_opts=ray_opts)
        if not s.side.compare.reference_control:  # else the control's own line said it
            print(f"wrote {path}; reuse it with --set compare.reference_exr={path}")
        return 0
    try:
        rep = run_compare(s, run_dir, progress=not args.no_progress, log=log, ray_opts=ray_opts)
    except ClusterInterrupted as e:
        kept = os.path.join(run_dir, "reference.exr")
        if not os.path.exists(kept):
            raise
        # The reference was complete before the budgets' tasks began: it is kept, for reuse.
        print(f"nlnrc-style: interrupted: {e.finished} of {e.total} budget tasks had finished, the rest were "
              f"cancelled; no report was written; kept the reference {kept} (reuse it with --set "
              f"compare.reference_exr={kept})",
              file=sys.stderr)
        return 130
    print(f"wrote {os.path.join(run_dir, 'report.json')}, {os.path.join(run_dir, 'report.html')}")
    cross, quarter = rep["crossover_seconds"], rep["quarter_error_seconds"]
    print(f"cached wins from {cross:.2f} s" if cross is not None else "cached did not win in the measured range")
    print(f"cached error <= 1/4 of exact's from {quarter:.2f} s" if quarter is not None
          else "cached error did not reach 1/4 of exact's in the measured range")
    if len(rep["by_exact_setting"]) > 1:
        for k, v in rep["by_exact_setting"].items():
            c, q = v["crossover_seconds"], v["quarter_error_seconds"]
            print(f"  against exact N = {k} alone: wins from {'-' if c is None else f'{c:.2f} s'}, "
                  f"1/4 from {'-' if q is None else f'{q:.2f} s'}")
    return 0


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    tune_malloc()
    try:
        if args.command == "render":
            return _render(args)
        if args.command == "train":
            return _train(args)
        if args.command == "compare":
            return _compare(args)
        raise AssertionError(args.command)
    except NlnrcError as e:
        if args.debug:
            raise
        from nlnrc_style.cluster import ClusterInterrupted

        print(f"nlnrc-style: {'' if isinstance(e, ClusterInterrupted) else 'error: '}{e}", file=sys.stderr)
        return getattr(e, "status", 2)
    except KeyboardInterrupt:  # before the work that keeps a partial result (loading, compiling kernels)
        if args.debug:
            raise
        print("nlnrc-style: interrupted", file=sys.stderr)
        return 130


if __name__ == "__main__":
    sys.exit(main())


def console() -> None:
    """Console-script entry point."""
    sys.exit(main())
