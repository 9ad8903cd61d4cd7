"""The ``nlnrc-style`` command line (a stable contract, see ARCHITECTURE.md).

``nlnrc-style render CONFIG [--mode exact|cached] [--checkpoint CKPT] [--spp N] [--seed S]
[--width W --height H] [--out FILE.exr] [--set key=value ...]``

Exit status 0 on success, 2 on bad input (one line naming file, key and problem; traceback only
with ``--debug``), 130 when interrupted (the partial image is written).
"""

from __future__ import annotations

import argparse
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


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="nlnrc-style", description="Stylized physically based rendering.")
    ap.add_argument("--debug", action="store_true", help="show tracebacks on errors")
    sub = ap.add_subparsers(dest="command", required=True)
    r = sub.add_parser("render", help="render a scene or run config")
    r.add_argument("config", help="a YAML/JSON file, a name in configs/, or a built-in (cornell-box)")
    r.add_argument("--mode", choices=("exact", "cached"), default="exact")
    r.add_argument("--checkpoint", default=None)
    r.add_argument("--spp", type=int, default=None, help="samples per pixel (overrides sampler.sample_count)")
    r.add_argument("--seed", type=int, default=None, help="random seed (default: the config's, else 0)")
    r.add_argument("--width", type=int, default=None)
    r.add_argument("--height", type=int, default=None)
    r.add_argument("--out", default=None, help="output EXR (default runs/<config>/<timestamp>/render.exr)")
    r.add_argument("--set", action="append", default=[], metavar="KEY=VALUE", help="override a config key")
    r.add_argument("--threads", type=int, default=None, help="tracing threads (default 2)")
    r.add_argument("--no-progress", action="store_true")
    r.add_argument("--debug", action="store_true", default=argparse.SUPPRESS, help=argparse.SUPPRESS)
    return ap


def _render(args) -> int:
    from nlnrc_style.render import RenderOptions, render_config

    if args.mode == "cached" or args.checkpoint is not None:
        raise ConfigError("cached rendering needs the neural radiance cache, which is not built yet", "--mode")
    opts = RenderOptions(spp=args.spp, seed=args.seed, width=args.width, height=args.height, out=args.out,
                         overrides=_parse_set(args.set), threads=args.threads, progress=not args.no_progress)
    rep = render_config(args.config, opts, log=lambda m: print(m, file=sys.stderr))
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


def main(argv: list[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    tune_malloc()
    try:
        if args.command == "render":
            return _render(args)
        raise AssertionError(args.command)
    except NlnrcError as e:
        if args.debug:
            raise
        print(f"nlnrc-style: error: {e}", file=sys.stderr)
        return 2


if __name__ == "__main__":
    sys.exit(main())


def console() -> None:
    """Console-script entry point."""
    sys.exit(main())
