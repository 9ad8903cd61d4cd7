"""Compiled (numba) kernels of the renderer's hot loops.

Scalar device functions (one ray) are written once and called from batch kernels that loop
over rays with ``prange``. The numpy-facing APIs (``bsdfs``, ``interaction``, ``rng``) call these
kernels, so tests of those APIs test the code the integrators run.
"""

# fastmath without 'nnan'/'ninf', so NaN and Inf checks keep their meaning.
JIT = dict(cache=True, fastmath={"nsz", "arcp", "contract", "afn"}, nogil=True)
