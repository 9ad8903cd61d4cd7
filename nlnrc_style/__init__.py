"""nlnrc_style: the renderer (scenes, Embree tracing, sampling, BSDFs, integrators, film, I/O).

This package never imports torch; the neural cache lives in ``cache/`` and plugs into the
integrators through a small protocol.
"""

import os as _os

# OpenMP threads (numba's parallel kernels, torch) spin after each parallel region by default
# and then compete with Embree's threads on the 2 cores; passive waiting made the Cornell box
# benchmark 10 % faster (Embree stages -20 %). Must be set before libgomp loads; override it
# in the environment if needed.
_os.environ.setdefault("OMP_WAIT_POLICY", "PASSIVE")

__version__ = "0.1.0"
