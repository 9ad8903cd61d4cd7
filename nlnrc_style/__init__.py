"""nlnrc_style: the renderer (scenes, Embree tracing, sampling, BSDFs, integrators, film, I/O).

This package never imports torch; the neural cache lives in ``cache/`` and plugs into the
integrators through a small protocol.
"""

__version__ = "0.1.0"
