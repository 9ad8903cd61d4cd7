"""The neural radiance cache (PyTorch, CPU): features, tiny-cuda-nn-style encodings, MLP, loss,
EMA, checkpoints. Implements the renderer's ``RadianceCache`` protocol (``query``)."""

import nlnrc_style as _nlnrc_style  # noqa: F401  (keys the numba cache before numba loads)
