"""Compiled (numba) kernels of the renderer's hot loops.

Scalar device functions (one ray) are written once and called from batch kernels that loop
over rays with ``prange``. The numpy-facing APIs (``bsdfs``, ``interaction``, ``rng``) call these
kernels, so tests of those APIs test the code the integrators run.
"""

# fastmath without 'nnan'/'ninf', so NaN and Inf checks keep their meaning.
# error_model "numpy": a division by zero gives inf / nan (caught and counted downstream) instead
# of raising inside a batch.
JIT = dict(cache=True, fastmath={"nsz", "arcp", "contract", "afn"}, nogil=True, error_model="numpy")


def serial_kernels() -> None:
    """Make the calling thread's kernels run serially (a worker thread's initializer: each worker
    is one thread of work)."""
    import numba

    numba.set_num_threads(1)
