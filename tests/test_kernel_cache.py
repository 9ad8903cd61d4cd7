"""The numba cache is keyed on the kernel sources (a warm cache must never run old code)."""

import os
import shutil
import subprocess
import sys

REPO = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PROBE = ("import nlnrc_style, numba, os; from numba.core import config; "
         "print(os.environ['NUMBA_CACHE_DIR'] + '|' + config.CACHE_DIR)")


def _env(root, base) -> dict:
    """A fresh process's environment: the sources under ``root``, the numba cache base ``base``."""
    env = dict(os.environ, PYTHONPATH=str(root), NUMBA_CACHE_DIR=str(base))
    env.pop("NLNRC_KERNEL_CACHE_BASE", None)
    return env


def _copy_sources(tmp_path):
    """A copy of the three packages under ``tmp_path/src`` (to edit), and a cache base beside it."""
    root = tmp_path / "src"
    for pkg in ("nlnrc_style", "cache", "training"):
        shutil.copytree(os.path.join(REPO, pkg), root / pkg, ignore=shutil.ignore_patterns("__pycache__"))
    return root, tmp_path / "numba"


def _cache_dir(root, base):
    out = subprocess.run([sys.executable, "-c", PROBE], cwd=root, env=_env(root, base), capture_output=True,
                         text=True, check=True).stdout.strip()
    ours, numbas = out.split("|")
    assert ours == numbas  # numba itself uses the folder
    assert os.path.dirname(ours) == str(base)
    return ours


def test_cache_folder_follows_every_kernel_source(tmp_path):
    root, base = _copy_sources(tmp_path)
    a = _cache_dir(root, base)
    assert _cache_dir(root, base) == a
    # An edit in a file whose functions are inlined elsewhere changes the folder ...
    bk = root / "nlnrc_style" / "kernels" / "bsdf_kernels.py"
    bk.write_text(bk.read_text() + "\n# edited\n")
    b = _cache_dir(root, base)
    assert b != a
    # ... an edit in a file without compiled code does not.
    out = root / "nlnrc_style" / "outputs.py"
    out.write_text(out.read_text() + "\n# edited\n")
    assert _cache_dir(root, base) == b


def test_a_docstring_naming_numba_is_not_a_kernel_source_and_children_share_the_folder(tmp_path):
    root, base = _copy_sources(tmp_path)
    a = _cache_dir(root, base)
    render = root / "nlnrc_style" / "render.py"
    render.write_text(render.read_text() + '\n"""the numba cache, named in a docstring"""\n')
    assert _cache_dir(root, base) == a
    # A subprocess of a process that imported the package (a test's, a Ray worker's) uses the
    # same folder, not one nested in it.
    child = ("import nlnrc_style, os, subprocess, sys; print(subprocess.run([sys.executable, '-c', "
             "'import nlnrc_style, os; print(os.environ[\"NUMBA_CACHE_DIR\"])'], capture_output=True, text=True, "
             "check=True).stdout.strip())")
    out = subprocess.run([sys.executable, "-c", child], cwd=root, env=_env(root, base), capture_output=True,
                         text=True, check=True).stdout.strip()
    assert out == a
