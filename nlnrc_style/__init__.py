"""nlnrc_style: the renderer (scenes, Embree tracing, sampling, BSDFs, integrators, film, I/O).

This package never imports torch; the neural cache lives in ``cache/`` and plugs into the
integrators through a small protocol.
"""

import os as _os
import re as _re

# OpenMP threads (numba's parallel kernels, torch) spin after each parallel region by default
# and then compete with Embree's threads on the 2 cores; passive waiting made the Cornell box
# benchmark 10 % faster (Embree stages -20 %). Must be set before libgomp loads; override it
# in the environment if needed.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")


def _no_numpy_hugepages() -> None:
    """Stop numpy asking for transparent huge pages on its large arrays (its default on Linux).

    With the kernel's THP ``defrag`` on ``madvise`` (these machines), each first touch of such
    an array may compact memory: writing 5 fresh 220 MB arrays took 2.47 s with the advice and
    0.32 s without (``design/PLATFORM.md``-style measurement, in the closing note of issue 12).
    Set ``NLNRC_NUMPY_HUGEPAGE=1`` to keep numpy's default."""
    if _os.environ.get("NLNRC_NUMPY_HUGEPAGE") == "1":
        return
    try:
        from numpy._core.multiarray import _set_madvise_hugepage
    except ImportError:  # numpy < 2
        try:
            from numpy.core.multiarray import _set_madvise_hugepage
        except ImportError:
            return
    _set_madvise_hugepage(False)


_no_numpy_hugepages()

__version__ = "0.1.0"


#: A source file that imports numba (its docstrings may name numba without making it a kernel file).
_USES_NUMBA = _re.compile(rb"^\s*(import numba|from numba)", _re.MULTILINE)


def _kernel_cache_dir() -> str:
    """The numba cache folder for the current kernel sources.

    numba's ``cache=True`` checks only the timestamp of the file a function is defined in, but the
    kernels inline device functions from other files, so an edit there left a warm cache running
    the old code. The folder is keyed on a hash of every source file of the three packages that
    imports numba; it lies under ``$NUMBA_CACHE_DIR`` if set, else the user cache directory. The
    eight most recent folders are kept."""
    import hashlib
    import shutil

    root = _os.path.dirname(_os.path.dirname(_os.path.abspath(__file__)))
    h = hashlib.sha256()
    for pkg in ("nlnrc_style", "cache", "training"):
        for dirpath, dirnames, files in sorted(_os.walk(_os.path.join(root, pkg))):
            dirnames.sort()
            for f in sorted(files):
                if f.endswith(".py"):
                    with open(_os.path.join(dirpath, f), "rb") as fh:
                        src = fh.read()
                    if _USES_NUMBA.search(src):
                        h.update(_os.path.relpath(_os.path.join(dirpath, f), root).encode() + b"\0" + src)
    # A subprocess (a test's, a Ray worker's) inherits the base its parent saw, "" for the default:
    # not its parent's NUMBA_CACHE_DIR, which is already a keyed folder (it would nest one more).
    base = _os.environ.get("NLNRC_KERNEL_CACHE_BASE")
    if base is None:
        base = _os.environ.get("NUMBA_CACHE_DIR", "")
    base = base or _os.path.join(
        _os.environ.get("XDG_CACHE_HOME") or _os.path.join(_os.path.expanduser("~"), ".cache"), "nlnrc-style", "numba")
    path = _os.path.join(base, h.hexdigest()[:16])
    if not _os.path.isdir(path):
        try:
            _os.makedirs(path, exist_ok=True)
            old = sorted((e for e in _os.scandir(base) if e.is_dir() and e.path != path),
                         key=lambda e: e.stat().st_mtime)
            for e in old[:-7]:
                shutil.rmtree(e.path, ignore_errors=True)
        except OSError:
            pass
    return path


# Must be set before numba is imported (it reads the variable once); the base is remembered so
# that subprocesses started with this environment key their cache on their own sources.
_os.environ.setdefault("NLNRC_KERNEL_CACHE_BASE", _os.environ.get("NUMBA_CACHE_DIR", ""))
_os.environ["NUMBA_CACHE_DIR"] = _kernel_cache_dir()
