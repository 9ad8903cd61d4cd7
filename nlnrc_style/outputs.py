"""Writing results: multi-layer EXR, PNG preview, JSON reports, all written atomically.

EXR channel names (readable by tev, Blender, OIIO):

==============  ============================================================
``R, G, B``     linear radiance, box-filtered mean over the pixel's samples
``albedo.R/G/B`` first-hit BSDF albedo (view independent, in [0, 1])
``N.X/Y/Z``     first-hit world-space shading normal (unit, averaged)
``Z``           first-hit camera-space depth (along the view axis), 0 = miss
``shape_id``    UINT: index of the shape hit by the pixel's sample 0, 2^32-1 = miss
``tree_nodes``  path tree only: vertices traced per camera sample (pixel mean)
``style_evals`` path tree only: style-function evaluations per camera sample
``inner_variance`` path tree only: sample variance of the inner samples at the
                camera vertex (mean over channels), 0 where it is not styled
``tone_*``      path tree with image-space tone: fractions of the samples whose first
                lifted vertex was inverted in closed form / by MLS / by a fallback,
                ``tone_extrapolated`` (fraction), ``tone_s_x/y`` (mean coordinate, px)
==============  ============================================================

Header attributes: ``seed``, ``spp`` (requested), ``spp_done`` (samples per pixel in the image, less
after an interrupt, a fraction when it stopped mid-pass), ``samples_done``, ``interrupted`` (0 / 1),
``mode``, ``config_hash``, ``config``, ``renderer``.
"""

from __future__ import annotations

import contextvars
import json
import os
import sys
import tempfile
import time
from contextlib import contextmanager

import numpy as np

from .errors import NlnrcError

MISS_ID = 0xFFFFFFFF


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


#: (temporary, target) pairs of the innermost :func:`all_or_nothing` block, None outside one.
_PENDING: contextvars.ContextVar[list | None] = contextvars.ContextVar("nlnrc_pending_writes", default=None)


@contextmanager
def atomic_path(path: str):
    """Yield a temporary path next to ``path``; rename it over ``path`` only on success (inside
    :func:`all_or_nothing`, when the whole block succeeds)."""
    d = os.path.dirname(os.path.abspath(path))
    os.makedirs(d, exist_ok=True)
    fd, tmp = tempfile.mkstemp(dir=d, prefix=".tmp-", suffix=os.path.splitext(path)[1])
    os.close(fd)
    deferred = False
    try:
        yield tmp
        # mkstemp makes the file private (0600); the result gets the permissions of a normal file.
        os.chmod(tmp, 0o666 & ~_umask())
        pending = _PENDING.get()
        if pending is not None:
            pending.append((tmp, path))
            deferred = True
        else:
            os.replace(tmp, path)
    finally:
        if not deferred and os.path.exists(tmp):
            os.remove(tmp)


@contextmanager
def all_or_nothing():
    """Files written through :func:`atomic_path` inside this block replace their targets together,
    after the last one is written; if any write fails, none does (the temporaries are removed and
    every target keeps what it held), so a run's outputs never mix two runs."""
    token = _PENDING.set([])
    ok = False
    try:
        yield
        ok = True
    finally:
        pending = _PENDING.get()
        _PENDING.reset(token)
        for tmp, path in pending:
            if ok:
                os.replace(tmp, path)
            elif os.path.exists(tmp):
                os.remove(tmp)


class OutputError(NlnrcError):
    """The result could not be written where asked; it was kept elsewhere (the message says where).
    The command line exits with ``status``."""

    status = 1


def check_writable(folder: str, key: str | None) -> None:
    """Fail (ConfigError naming ``key``) unless files can be created in ``folder``, or in the nearest
    folder above it that exists (the folders below are made later): a file where a folder is
    expected, a read-only or pseudo file system. Creates and removes one probe file, nothing else."""
    from .errors import ConfigError

    probe = os.path.abspath(folder)
    while not os.path.lexists(probe):
        parent = os.path.dirname(probe)
        if parent == probe:
            break
        probe = parent
    if not os.path.isdir(probe):
        raise ConfigError(f"cannot write {folder}: {probe} is a file, not a folder", key)
    try:
        fd, tmp = tempfile.mkstemp(dir=probe, prefix=".nlnrc-write-test-")
        os.close(fd)
        os.remove(tmp)
    except OSError as e:
        raise ConfigError(f"cannot write {folder}: cannot create files in {probe} ({e.strerror or e})", key) from None


def rescue_dir() -> str:
    """A new folder for a result that could not be written where asked: in the temporary folder
    ($TMPDIR, /tmp), else the home folder. OutputError (one line) when neither can be written."""
    for base in (None, os.path.expanduser("~")):
        try:
            return tempfile.mkdtemp(prefix="nlnrc-style-rescue-", dir=base)
        except OSError:
            continue
    raise OutputError("no writable folder for the result (temporary folder and home): it is lost")


def new_run_dir(parent: str) -> str:
    """Create and return a new run folder ``parent/<timestamp>`` that no other run shares.

    The folder is made with an exclusive ``mkdir``: a run started in the same second as another
    (parallel renders) gets ``<timestamp>-2``, ``-3``, ... instead of writing into the same folder."""
    os.makedirs(parent, exist_ok=True)
    stamp = time.strftime("%Y%m%d-%H%M%S")
    for i in range(1, 10000):
        d = os.path.join(parent, stamp if i == 1 else f"{stamp}-{i}")
        try:
            os.mkdir(d)
        except FileExistsError:
            continue
        return d
    raise OSError(f"no free run folder name under {parent}")


def write_exr(path: str, images: dict[str, np.ndarray], meta: dict | None = None) -> None:
    """Write the film images of :meth:`Film.images` as one multi-layer EXR (float32)."""
    c = np.ascontiguousarray
    rgb = images["rgb"].astype(np.float32)
    channels = {"RGB": c(rgb), "albedo": c(images["albedo"].astype(np.float32))}
    n = images["normal"].astype(np.float32)
    for i, ax in enumerate("XYZ"):
        channels[f"N.{ax}"] = c(n[..., i])
    channels["Z"] = c(images["depth"].astype(np.float32))
    sid = images["shape_id"].astype(np.int64)
    channels["shape_id"] = c(np.where(sid < 0, MISS_ID, sid).astype(np.uint32))
    for k, v in images.items():
        if k not in ("rgb", "albedo", "normal", "depth", "shape_id"):
            channels[k] = c(v.astype(np.float32))
    write_exr_channels(path, channels, meta)


def write_exr_channels(path: str, channels: dict[str, np.ndarray], meta: dict | None = None) -> None:
    """Write EXR channels by name (contiguous (H, W) or (H, W, 3) arrays, as :func:`read_exr`
    returns them) with ``meta`` in the header (numbers as they are, the rest as strings), ZIP
    compressed, atomically."""
    import OpenEXR

    header = {"compression": OpenEXR.ZIP_COMPRESSION, "type": OpenEXR.scanlineimage}
    for k, v in (meta or {}).items():
        header[k] = v if isinstance(v, (int, float)) else str(v)
    with atomic_path(path) as tmp:
        with OpenEXR.File(header, channels) as f:
            f.write(tmp)


def read_exr(path: str) -> tuple[dict[str, np.ndarray], dict]:
    """Read an EXR written by :func:`write_exr`: (channels by name, header)."""
    import OpenEXR

    with OpenEXR.File(path, separate_channels=True) as f:
        ch = {k: np.array(v.pixels) for k, v in f.channels().items()}
        header = dict(f.header())
    return ch, header


def read_exr_rgb(path: str) -> np.ndarray:
    """The (H, W, 3) float32 RGB layer of an EXR."""
    ch, _ = read_exr(path)
    return np.stack([ch["R"], ch["G"], ch["B"]], axis=-1).astype(np.float32)


def to_srgb8(rgb: np.ndarray, exposure: float = 0.0) -> np.ndarray:
    """Linear RGB -> 8-bit sRGB (clipped), (H, W, 3) uint8."""
    x = np.clip(np.nan_to_num(rgb * 2.0**exposure, nan=0.0), 0.0, 1.0)
    s = np.where(x <= 0.0031308, 12.92 * x, 1.055 * np.power(x, 1.0 / 2.4) - 0.055)
    return (s * 255.0 + 0.5).astype(np.uint8)


def write_png(path: str, rgb: np.ndarray) -> None:
    from PIL import Image

    with atomic_path(path) as tmp:
        Image.fromarray(to_srgb8(rgb)).save(tmp, format="PNG")


def json_safe(o):
    """``o`` with numpy values made plain and non-finite floats made None (JSON has no NaN or
    Infinity: Python's ``json`` writes them as bare words that other readers reject)."""
    if isinstance(o, dict):
        return {k: json_safe(v) for k, v in o.items()}
    if isinstance(o, (list, tuple)):
        return [json_safe(v) for v in o]
    if isinstance(o, np.ndarray):
        return json_safe(o.tolist())
    if isinstance(o, (float, np.floating)):
        return float(o) if np.isfinite(o) else None
    return o


def write_json(path: str, data: dict) -> None:
    """Write ``data`` as strict JSON (non-finite numbers become null), atomically."""
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            json.dump(json_safe(data), f, indent=2, default=_json_default, allow_nan=False)
            f.write("\n")


def write_text(path: str, text: str) -> None:
    with atomic_path(path) as tmp:
        with open(tmp, "w") as f:
            f.write(text)


def progress_bar(total: int, desc: str, unit: str = "it", initial: int = 0, unit_scale: bool = False,
                 stream=None, lines: int = 10):
    """The progress display of every command, on ``stream`` (default: standard error).

    On a terminal, a tqdm bar redrawn in place. On anything else (CI, a log file, a pipe), where
    a redrawn bar is thousands of carriage-return updates, a :class:`PlainProgress`: about
    ``lines`` plain lines in all. Both have tqdm's ``update``, ``set_postfix`` and ``close``."""
    stream = sys.stderr if stream is None else stream
    isatty = getattr(stream, "isatty", None)
    try:
        tty = bool(isatty()) if isatty is not None else False
    except (ValueError, OSError):  # a closed stream
        tty = False
    if tty:
        from tqdm import tqdm

        return tqdm(total=total, initial=initial, desc=desc, unit=unit, unit_scale=unit_scale, file=stream,
                    dynamic_ncols=True, leave=False)
    return PlainProgress(total, desc, unit, initial, unit_scale, stream, lines)


class PlainProgress:
    """Progress as plain lines (no carriage returns): one each time another ``1/lines`` of the
    total is done, and one on ``close`` (``100%``, or where it stopped), e.g.
    ``render x.yaml: 40% (26.2k/65.5k spl, 1.3 s, 20.1k spl/s, ETA 2 s)`` (tqdm's bar shows
    the ETA too)."""

    def __init__(self, total, desc, unit="it", initial=0, unit_scale=False, stream=None, lines=10):
        self.total, self.desc, self.unit, self.unit_scale = total, desc, unit, unit_scale
        self.n = self.initial = initial
        self.stream = sys.stderr if stream is None else stream
        self.step = max(total, 1) / max(lines, 1)
        self.next = (int(initial / self.step) + 1) * self.step
        self.postfix = ""
        self.closed = False
        self.t0 = time.perf_counter()

    def update(self, n: int = 1) -> None:
        self.n += n
        if self.n >= self.next and self.n < self.total:
            self._line()
            self.next = (int(self.n / self.step) + 1) * self.step

    def set_postfix(self, **kw) -> None:
        self.postfix = ", ".join(f"{k}={v}" for k, v in kw.items())

    def close(self) -> None:
        if not self.closed:
            self.closed = True
            self._line(" (stopped)" if self.n < self.total else "")

    def _fmt(self, x: float) -> str:
        if not self.unit_scale:
            return f"{x:.0f}" if float(x).is_integer() else f"{x:.3g}"
        from tqdm import tqdm

        return tqdm.format_sizeof(x)

    def _line(self, note: str = "") -> None:
        dt = time.perf_counter() - self.t0
        rate = (self.n - self.initial) / dt if dt > 0 else 0.0
        pct = 100.0 * self.n / self.total if self.total else 100.0
        extra = f", {self.postfix}" if self.postfix else ""
        eta = f", ETA {(self.total - self.n) / rate:.0f} s" if rate > 0 and self.n < self.total and not note else ""
        self.stream.write(f"{self.desc}: {pct:.0f}% ({self._fmt(self.n)}/{self._fmt(self.total)} {self.unit}, "
                          f"{dt:.1f} s, {self._fmt(rate)} {self.unit}/s{eta}{extra}){note}\n")
        self.stream.flush()


def _json_default(o):
    if isinstance(o, np.ndarray):
        return o.tolist()
    if isinstance(o, (np.integer,)):
        return int(o)
    if isinstance(o, (np.floating,)):
        return float(o)
    return str(o)
